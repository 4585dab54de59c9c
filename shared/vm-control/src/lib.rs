//! [internal] The uncalibrated controller, without any IPC: route planning
//! in image space ([`route`]), the cycle step ([`Controller`]) and the
//! planner thread that keeps planning off the cycle thread
//! ([`PlannerThread`]).
//!
//! Depends on the maps, the planner and the image sightings only: it knows
//! the number of joints and nothing else of the arm or the cameras.
#![deny(missing_docs)]

mod controller;
pub mod route;
mod worker;

pub use controller::{ControlParams, Controller, Mode, RouteRequest, Sensed, Step};
pub use route::{plan_route, Leg, Route, RouteContext, RouteParams};
pub use worker::{mask_from_codes, Frames, PlanDone, PlanJob, PlannerThread};
