//! The training loop of the fields: its settings, the training rays of a dataset, the
//! geometry fit and the contrastive feature fit (kernels in `super::kernels`).

pub mod feature_fit;
pub mod fit;
pub mod fit_settings;
pub mod training_rays;
