//! Code generation for gearforge: the controller IR and its C and Rust emitters.
//!
//! Built on the contracts of `gearforge-core` (`NormalForm`, `Design`); it never reads YAML.
