//! The integration tests, one module per former test file, in one test binary (as ripgrep
//! does): wgpu, naga and plotters are linked once instead of once per file. Run them all with
//! `cargo test --release --test it`, one module's with a filter: `cargo test --release --test
//! it detect::`.
//!
//! Every test runs in this one process, beside the others (on `--test-threads` threads), so
//! none may count on a process of its own: no test changes process-wide settings (environment
//! variables, the current folder, rayon's global pool, `rotorcast::cancel`); tests that read
//! GPU timings or counters open stages of their own (`gpu_common::own_gpu`), not the shared
//! ones; `hdf5_fuzz` installs the binary's global allocator and panic hook, which count only
//! its own threads.
//!
//! A new test file goes in this folder with a `mod` line below; `test_hygiene` fails on a test
//! file left directly in `tests/` (`autotests = false`: it would not be built) or one without
//! its `mod` line. proptest saves a module's failing cases in
//! `tests/proptest-regressions/NAME.txt` (its default `SourceParallel`: a folder beside the one
//! holding `main.rs`) and replays them first.

mod common;
mod gpu_common;
mod hdf5_support;

mod align;
mod cli_decode;
mod cli_demo_bench;
mod cli_hardening;
mod cli_info;
mod crossval;
mod detect;
mod docs_links;
mod eval_cli;
mod eval_runs;
mod eval_synthetic;
mod eval_tune;
mod eval_windows;
mod formats_corrupt;
mod formats_fixtures;
mod formats_fuzz_annotations;
mod formats_parallel;
mod formats_proptest;
mod formats_roundtrip;
mod formats_seek;
mod formats_sequence;
mod fred_annotations;
mod gpu_check_script;
mod gpu_cli;
mod gpu_detect;
mod gpu_ranges;
mod gpu_sequences;
mod gpu_shaders;
mod gpu_stages;
mod hdf5_ecf;
mod hdf5_fixtures;
mod hdf5_fuzz;
mod hdf5_writer;
mod memory_bound;
mod plots_figures;
mod rpm_builder_oracle;
mod rpm_cli;
mod rpm_host;
mod rpm_oracle;
mod rpm_stages;
mod rpm_synthetic;
mod synth_dataset;
mod synth_physics;
mod test_hygiene;
mod track_kalman;
mod track_methods;
mod track_models;
