//! The embedded simulator: numeric, deterministic and fast.
//!
//! A plant is a trait ([`Plant`]): the normal form itself ([`NormalFormPlant`], with constant or
//! time-varying coefficients), the physical gear train in its own coordinates
//! ([`PhysicalTrain`], with true dead-zone backlash and smoothed Coulomb friction), or the
//! linear equations of motion of an `equations:` model ([`LinearPlant`]).
//! One integrator per file ([`Rk4`]). A sampled-data loop, built as a [`Simulation`], runs a
//! [`Controller`] at a fixed sample time with zero-order hold, against a [`Reference`] with
//! derivatives, with optional seeded [`Noise`] on the disturbance, on the measurement and on the
//! sample time, and returns plain data: a [`Trace`] with [`Metrics`].
//!
//! ```
//! use gearforge_core::sim::{Coef, LinearStateFeedback, NormalFormPlant, SimConfig, Simulation, Sine};
//!
//! // x' = u with u = -2 x + 2 w, tracking w = sin(t).
//! let plant = NormalFormPlant::new(vec![Coef::Const(0.0)], Coef::Const(1.0)).unwrap();
//! let mut ctrl = LinearStateFeedback::new(vec![2.0], 2.0).unwrap();
//! let reference = Sine { amplitude: 1.0, frequency: 1.0 };
//! let cfg = SimConfig { duration: 10.0, sample_time: 0.01, step: 0.005, record_every: 10, settle_time: 5.0 };
//! let trace = Simulation::new(&plant, &reference, &cfg)
//!     .initial_state(&[0.0])
//!     .run(&mut ctrl)
//!     .unwrap();
//! assert_eq!(trace.metrics.samples, 1000);
//! assert_eq!(trace.t.len(), 100);
//! assert!(trace.diverged_at.is_none());
//! assert!(trace.metrics.max_abs_e_after_settle < 0.5);
//! ```

mod controller;
mod error;
mod linear;
mod noise;
mod plant;
mod reference;
mod rk4;
mod run;

pub use controller::{Controller, LinearStateFeedback};
pub use error::SimError;
pub use linear::LinearPlant;
pub use noise::Noise;
pub use plant::{COULOMB_V_EPS, Coef, Link, NormalFormPlant, PhysicalTrain, Plant, TrainParams};
pub(crate) use reference::sample as sample_reference;
pub use reference::{FnReference, Reference, Sine, SmoothStep, Steps};
pub use rk4::Rk4;
pub use run::{DIVERGENCE_BOUND, MAX_SAMPLES, MAX_STEPS, Metrics, SimConfig, Simulation, Trace};
