//! Procedural macros for gearforge (the `controller!` macro is a thin shim over
//! `gearforge-codegen`).
