//! `som_controller`'s cycles ([`stage`]: following routes, or learning
//! online through [`learn`]), as a library: the binary drives them with
//! `vm_node::run`, the no-allocation tests drive them by hand.

pub mod learn;
pub mod stage;
