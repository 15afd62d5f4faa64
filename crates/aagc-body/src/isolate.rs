//! Running a piece of work so that a panic inside it becomes an error value, said once: the
//! panic is caught, and the panic hook's own message (`thread 'main' panicked at …`) is not
//! printed for it, so the caller's error report is the only one. Used where one bad input must
//! not end the whole run (each file of `aagc prepare`), where a dependency may panic on a
//! malformed input (tract on a broken ONNX graph), and at the C ABI.
//!
//! Panics outside [`catch`] are printed as before: the hook installed on first use hands them to
//! the hook that was in place.

use std::cell::Cell;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Once;

thread_local! {
    /// How many [`catch`] calls are active on this thread.
    static QUIET: Cell<usize> = const { Cell::new(0) };
}

fn install_hook() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if QUIET.with(Cell::get) == 0 {
                previous(info);
            }
        }));
    });
}

/// The text of a panic payload.
pub fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(a panic payload that is not a string)".to_string()
    }
}

/// Runs `f`; a panic in it is returned as `Err(its message)` without being printed. The work
/// must not leave shared state half-changed on a panic (it is asserted unwind-safe): callers
/// pass work on its own inputs, whose partial results are dropped.
pub fn catch<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    install_hook();
    QUIET.with(|q| q.set(q.get() + 1));
    let r = catch_unwind(AssertUnwindSafe(f));
    QUIET.with(|q| q.set(q.get() - 1));
    r.map_err(|payload| panic_text(&*payload))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_its_message_and_nested_catches_unwind_the_count() {
        assert_eq!(catch(|| 3), Ok(3));
        let e = catch(|| -> u8 { panic!("bad file at line {}", 7) }).unwrap_err();
        assert_eq!(e, "bad file at line 7");
        let outer = catch(|| catch(|| panic!("inner")).unwrap_err());
        assert_eq!(outer.as_deref(), Ok("inner"));
        assert_eq!(QUIET.with(Cell::get), 0);
    }
}
