//! The AAGC-LSTM trainer: the hand-written backward pass through time ([`grad`]); loss,
//! optimiser, batching, augmentation and the training loop follow in later modules.

pub mod grad;
