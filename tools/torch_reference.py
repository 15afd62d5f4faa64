"""The AAGC-LSTM network and its LLW loss in PyTorch: an independent peer for the trainer.

The network of DESIGN.md ("The network"), written as a PyTorch user would write it (eager
mode, autograd for the gradients), on the parameter names and layouts of
`../shared/golden/README.md`:

- `inp.{A [N,N], W [12,H], b [H]}`, `out.{A, W [H,9], b [9]}`: `Z = A (X W) + b`;
- `l{1,2}{f,b}.{A [4,N,N], W [In+H,4H], b [4H]}`: per step `z = [x_t, h_{t-1}] W`, gate k
  (i, f, g, o) gets `A[k] z_k + b_k`; `c = σ(f) c + σ(i) tanh(g)`, `h = tanh(c) σ(o)`, the
  output is `tanh(h)`; the backward cell runs from the last frame; a layer's output is the sum
  of its directions; zero initial state; no dropout;
- loss: mean over batch and frames of `Σ_n λ_n Σ_f (pred − y)²` with the LLW weights.

It is used by `aagc bench` (not by the tests' pass/fail), which embeds this file. Usage:

    python tools/torch_reference.py
        prints {"version": torch.__version__} (exit 3 when torch or numpy is missing)
    python tools/torch_reference.py check-golden ../shared/golden/aagc_lstm_tiny.npz
        float64 forward, loss and every gradient against the golden values of the independent
        JAX implementation; prints the largest relative difference, exit 1 above 1e-9
    python tools/torch_reference.py bench SECONDS MAX_RUNS TOL THREADS < CASE
        CASE on stdin: one JSON line `{"tensors": [[name, [shape...]], ...]}`, then each
        tensor's float32 values (little-endian, row-major) in that order: the parameters, `x`,
        `y`, and our results `loss`, `grad_x` and `grad.<name>`. Computes the loss and
        gradients in float32 and compares them with ours **before timing** (largest
        |Δ| / max |ours| per tensor above TOL: `{"mismatch": …}`, exit 4); then times one
        training step (forward, loss, backward to every parameter and to x) on THREADS intra-op
        threads for at least SECONDS (at least once, at most MAX_RUNS) and prints one JSON
        object.
"""

import json
import sys
import time

try:
    import numpy as np
    import torch
except Exception as e:  # the probe reports what is missing
    print(json.dumps({"error": "%s: %s" % (type(e).__name__, e)}))
    sys.exit(3)

# LLW node weights (DESIGN.md, Eq. 5): legs 1.0, arms 0.5, torso 0.25.
LLW = [1, 1, 0.25, 1, 1, 0.25, 0.25, 0.25, 0.5, 0.5, 0.25, 0.5, 0.5, 0.5, 0.5]


def aagc(p, name, x):
    """`A (X W) + b` on `x [B, T, N, F]`."""
    return torch.matmul(p[name + ".A"], torch.matmul(x, p[name + ".W"])) + p[name + ".b"]


def cell(p, name, x, backward):
    """One direction over `x [B, T, N, In]`: the outputs `tanh(h_t)`, `[B, T, N, H]`."""
    a, w, b = p[name + ".A"], p[name + ".W"], p[name + ".b"]
    bsz, frames, n, fin = x.shape
    hid = w.shape[1] // 4
    zx = torch.matmul(x, w[:fin])  # every frame's input projection at once
    wh = w[fin:]
    bias = b.view(4, 1, 1, hid)
    h = x.new_zeros(bsz, n, hid)
    c = x.new_zeros(bsz, n, hid)
    out = [None] * frames
    order = range(frames - 1, -1, -1) if backward else range(frames)
    for t in order:
        z = zx[:, t] + torch.matmul(h, wh)  # [B, N, 4H]
        z = z.view(bsz, n, 4, hid).permute(2, 0, 1, 3)  # [4, B, N, H]
        g = torch.matmul(a.unsqueeze(1), z) + bias  # gate k mixed by A[k]
        i, f, gg, o = g.unbind(0)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(gg)
        h = torch.tanh(c) * torch.sigmoid(o)
        out[t] = torch.tanh(h)
    return torch.stack(out, 1)


def layers_of(p):
    """Layer count and whether the network is bidirectional, from the parameter names."""
    layers = 0
    while "l%df.W" % (layers + 1) in p:
        layers += 1
    return layers, "l1b.W" in p


def forward(p, x):
    layers, bidirectional = layers_of(p)
    y = aagc(p, "inp", x)
    for l in range(1, layers + 1):
        nxt = cell(p, "l%df" % l, y, False)
        if bidirectional:
            nxt = nxt + cell(p, "l%db" % l, y, True)
        y = nxt
    return aagc(p, "out", y)


def llw_loss(pred, y):
    lam = pred.new_tensor(LLW).view(1, 1, -1, 1)
    return (((pred - y) ** 2) * lam).sum((2, 3)).mean()


def step(p, x, y):
    """One training step's work: forward, loss, gradients of every parameter and of x."""
    for t in list(p.values()) + [x]:
        t.grad = None
    loss = llw_loss(forward(p, x), y)
    loss.backward()
    return loss


def rel(got, want):
    """max |got − want| / max |want| (0 for two zero tensors)."""
    got, want = np.asarray(got, dtype=np.float64), np.asarray(want, dtype=np.float64)
    scale = float(np.max(np.abs(want))) if want.size else 0.0
    diff = float(np.max(np.abs(got - want))) if want.size else 0.0
    if scale == 0.0:
        return diff
    return diff / scale


def compare(p, x, loss, ref):
    """Largest relative difference over the loss, ∂L/∂x and every ∂L/∂θ, and its name."""
    worst = [("loss", rel(loss.item(), ref["loss"]))]
    worst.append(("grad_x", rel(x.grad.numpy(), ref["grad_x"])))
    for name, t in p.items():
        worst.append(("grad." + name, rel(t.grad.numpy(), ref["grad." + name])))
    return max(worst, key=lambda kv: kv[1] if kv[1] == kv[1] else float("inf"))


def is_param(name):
    return name not in ("x", "y", "pred", "loss", "grad_x") and not name.startswith("grad.")


def check_golden(path):
    z = np.load(path)
    p = {k: torch.tensor(z[k], dtype=torch.float64, requires_grad=True) for k in z.files if is_param(k)}
    x = torch.tensor(z["x"], dtype=torch.float64, requires_grad=True)
    y = torch.tensor(z["y"], dtype=torch.float64)
    loss = step(p, x, y)
    pred = forward(p, x).detach().numpy()
    ref = {k: z[k] for k in z.files}
    name, worst = compare(p, x, loss, ref)
    pred_rel = rel(pred, z["pred"])
    ok = worst <= 1e-9 and pred_rel <= 1e-9
    print(json.dumps({"torch": torch.__version__, "pred_rel": pred_rel, "worst": name,
                      "worst_rel": worst, "ok": ok}))
    sys.exit(0 if ok else 1)


def read_case(stream):
    header = json.loads(stream.readline())
    data = stream.read()
    arrays, offset = {}, 0
    for name, shape in header["tensors"]:
        count = int(np.prod(shape)) if shape else 1
        arrays[name] = np.frombuffer(data, dtype="<f4", count=count, offset=offset).reshape(shape)
        offset += 4 * count
    if offset != len(data):
        raise ValueError("case: %d bytes of tensors, %d given" % (offset, len(data)))
    return arrays


def bench(seconds, max_runs, tol, threads):
    torch.set_num_threads(threads)
    torch.set_num_interop_threads(1)
    case = read_case(sys.stdin.buffer)
    p = {k: torch.tensor(v.copy(), requires_grad=True) for k, v in case.items() if is_param(k)}
    x = torch.tensor(case["x"].copy(), requires_grad=True)
    y = torch.tensor(case["y"].copy())
    loss = step(p, x, y)  # also the warm-up
    name, worst = compare(p, x, loss, case)
    common = {"version": torch.__version__, "threads": torch.get_num_threads(),
              "loss": loss.item(), "worst": name}
    if not worst <= tol:
        finite = worst == worst and abs(worst) != float("inf")
        print(json.dumps(dict(common, mismatch=worst if finite else str(worst))))
        sys.exit(4)
    times, start = [], time.perf_counter()
    while not times or (len(times) < max_runs and time.perf_counter() - start < seconds):
        t = time.perf_counter()
        step(p, x, y)
        times.append(time.perf_counter() - t)
    peak = None
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                peak = float(line.split()[1]) / 1024.0
    except OSError:
        pass
    print(json.dumps(dict(common, runs=len(times), seconds=sum(times), worst_rel=worst,
                          peak_mb=peak)))


def main(argv):
    if len(argv) < 2:
        print(json.dumps({"version": torch.__version__}))
    elif argv[1] == "check-golden" and len(argv) == 3:
        check_golden(argv[2])
    elif argv[1] == "bench" and len(argv) == 6:
        bench(float(argv[2]), int(argv[3]), float(argv[4]), int(argv[5]))
    else:
        print(__doc__, file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main(sys.argv)
