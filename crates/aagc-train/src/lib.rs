//! The AAGC-LSTM trainer: the loss ([`loss`]), backward through time ([`grad`]), Adam with
//! decay and clipping ([`optim`]), random-window batches with contralateral augmentation ([`batch`]), resumable
//! checkpoints ([`checkpoint`]) and the training loop ([`train`]).

pub mod batch;
pub mod checkpoint;
mod error;
pub mod fast_grad;
pub mod grad;
pub mod loss;
pub mod optim;
pub mod options;
pub mod root_fit;
pub mod tp;
pub mod train;

pub use error::{Result, TrainError};
