//! The learner library: the preference model M(θ) and its meta-learning algorithms
//! (spec/mpl.md section 5).
//!
//! The network's forward pass, backward pass and exact Hessian-vector product (Pearlmutter's
//! R-operator applied to the backward pass) are written here by hand, because no Rust
//! autodiff crate offers second-order gradients; every one of them is tested against finite
//! differences and against the JAX peer's golden vectors (`peers/meta`). Their dense products
//! are faer's matrix multiply ([`kernel`]). The library knows nothing of simulated users or of
//! iceoryx2.
//!
//! Parameters are one flat vector laid out as the peer lays them out: layer by layer, the
//! weight matrix W (`[fan_in, fan_out]`, row-major) then the bias b.

pub mod activation;
pub mod adam;
pub mod dataset;
pub mod eval;
pub mod golden;
mod hvp;
pub mod kernel;
pub mod maml;
mod meta_batch;
pub mod meta_sgd;
pub mod mlp;
pub mod online;
pub mod online_protocol;
pub mod real;
pub mod train;
pub mod weights;

pub use dataset::{Split, TaskSet};
pub use maml::{fomaml_gradient, maml_gradient, reptile_gradient, Task};
pub use mlp::{Batch, Mlp, Tape};
pub use online_protocol::TaskKind;
pub use train::{Algo, TrainConfig};
pub use weights::{Model, WeightsError};
