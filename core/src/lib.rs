//! gearforge core: the model language ([`model`]), the expression language ([`expr`]), symbolic
//! reduction to the normal form, controller design and the simulator.

pub mod expr;
