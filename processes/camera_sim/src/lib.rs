//! `camera_sim`'s cycle ([`stage`]), as a library: the binary drives it
//! with `vm_node::run`, the no-allocation tests drive it by hand.

pub mod stage;
