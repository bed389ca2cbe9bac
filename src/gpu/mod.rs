//! The GPU path: the RPM stages as WGSL compute kernels (wgpu), many jobs of many drones and
//! frames per dispatch, bit-exact with the CPU stages of [`crate::rpm::cpu`].
//!
//! One WGSL file per stage under `shaders/`, named like its CPU mirror; the host side is split
//! by responsibility: [`interface`] (the contract with the kernels, defined once), [`kernels`]
//! (pipelines and what each dispatch does in parallel), `bindings` (layouts and bind groups from
//! the contract), `pool` (buffers reused across groups), `readback` (named result parts) and
//! [`stages`] (a batch's groups: upload, record, read back, finish on the CPU).
//!
//! | kernel (`shaders/`)        | CPU mirror                          | computes                                |
//! |----------------------------|-------------------------------------|-----------------------------------------|
//! | `freq_map.wgsl`            | [`cpu::freq_map`]                   | `F` per cell; all events per cell        |
//! | `scan.wgsl`                | (prefix sums)                       | cell offsets; the sort's positions       |
//! | `pixel_sort.wgsl`          | [`cpu::pixel_sort`]                 | stable radix sort by cell, per job       |
//! | `threshold.wgsl`           | [`cpu::threshold`]                  | `|A|`, `τ`, `|P|`, `ΣF` per job          |
//! | `period_hist.wgsl`         | [`cpu::period_hist`], [`cpu::rotor_hist`] | `H` per job, per (job, rotor)      |
//! | `burst_intervals.wgsl`     | [`refined::burst_intervals`]        | the refined method's intervals (×2, exact) |
//! | `detect_freq_map.wgsl`     | [`detect::freq_map::step`]          | the detector's per-pixel state and window slots ([`GpuFrequencyMap`]) |
//!
//! What stays on the CPU: job building ([`crate::rpm::jobs`]), the paper's peak pick
//! ([`crate::rpm::peak`]), the refined fit ([`crate::rpm::refined`]), the k-means rotor split
//! ([`crate::rpm::rotors`]; its labels are uploaded for `rotor_hist`), and everything after RPM
//! (Kalman filters, rollout, scoring). All GPU outputs are integers (counts, times, doubled
//! burst centres), so CPU and GPU give the same rows bit for bit.
//!
//! [`cpu::freq_map`]: crate::rpm::cpu::freq_map
//! [`cpu::pixel_sort`]: crate::rpm::cpu::pixel_sort
//! [`cpu::threshold`]: crate::rpm::cpu::threshold
//! [`cpu::period_hist`]: crate::rpm::cpu::period_hist
//! [`cpu::rotor_hist`]: crate::rpm::cpu::rotor_hist
//! [`refined::burst_intervals`]: crate::rpm::refined::burst_intervals
//! [`detect::freq_map::step`]: crate::detect::freq_map::step

mod bindings;
pub mod device;
pub mod interface;
pub mod kernels;
mod pool;
mod readback;
pub mod shaders;
pub mod stages;

pub use device::{describe, GpuDevice, Need};
pub use kernels::{Kernel, KernelWork};
pub use stages::detect::{GpuFrequencyMap, GpuMapSnapshot};
pub use stages::{GpuStages, GpuTimings, GroupOutputs};
