//! `visuomotor`: train, evaluate, draw and benchmark the visuo-motor maps.
//! The command line is in `cli.rs`, one function per command in
//! `commands.rs`.

mod cli;
mod commands;

use clap::Parser;
use cli::{Cli, Cmd};
use std::process::ExitCode;

fn main() -> ExitCode {
    // As the controller runs its planner: freed grids are reused without
    // page faults (bench-plan measures what the product does).
    vm_ipc::keep_freed_memory();
    let cli = Cli::parse();
    commands::ALLOW_OTHER_CELL.store(cli.allow_other_cell, std::sync::atomic::Ordering::Relaxed);
    let result = match cli.cmd {
        Cmd::Run(a) => commands::main_job(a),
        Cmd::Train(a) => commands::train(a),
        Cmd::Eval(a) => commands::eval(a),
        Cmd::Figure(a) => commands::figure(a),
        Cmd::Bench(a) => commands::bench(a),
        Cmd::Plan(a) => commands::plan(a),
        Cmd::BenchPlan(a) => commands::bench_plan(a),
        Cmd::BenchGroup(a) => commands::bench_group(a),
        Cmd::BenchCells(a) => commands::bench_cells(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            vm_node::errln!("visuomotor: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
