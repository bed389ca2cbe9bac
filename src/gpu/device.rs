//! Adapter choice and the device. wgpu's environment variables are honoured: `WGPU_BACKEND`
//! (through `InstanceDescriptor::with_env`), `WGPU_ADAPTER_NAME` (a case-insensitive part of
//! the adapter's name) and `WGPU_POWER_PREF` (which of two hardware adapters comes first).

use super::interface::{MAX_STORAGE_BINDINGS, WG};
use crate::error::{Error, Result};
use std::sync::{Arc, Mutex};

/// Which adapters a caller accepts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Need {
    /// A hardware adapter (discrete, integrated or virtual GPU): `--backend auto`. A software
    /// rasteriser such as lavapipe is slower than the CPU path, so it is not taken.
    Hardware,
    /// Any adapter, software ones included: `--backend gpu`.
    Any,
}

/// An open device and what it can do.
pub struct GpuDevice {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    /// Set by wgpu when the device is lost (driver reset, out of memory on some drivers).
    lost: Arc<Mutex<Option<String>>>,
}

/// `NAME (BACKEND, DEVICE TYPE)`, as every run prints it.
pub fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

/// Preference among adapters: hardware first (discrete, integrated, virtual, other), software last.
fn rank(t: wgpu::DeviceType, power: Option<wgpu::PowerPreference>) -> u8 {
    use wgpu::DeviceType::*;
    match (t, power) {
        (IntegratedGpu, Some(wgpu::PowerPreference::LowPower)) => 0,
        (DiscreteGpu, _) => 1,
        (IntegratedGpu, _) => 2,
        (VirtualGpu, _) => 3,
        (Other, _) => 4,
        (Cpu, _) => 5,
    }
}

/// A Vulkan instance probes Wayland for surfaces, and libwayland prints "error:
/// XDG_RUNTIME_DIR is invalid or not set" on every run of a headless machine (CI, a cluster
/// node) where that variable is unset. This compute-only tool presents nothing, so it points
/// the variable at the temporary folder once, before the first instance, where it is unset.
fn quiet_surface_probe() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
            std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
        }
    });
}

fn instance() -> wgpu::Instance {
    quiet_surface_probe();
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle().with_env())
}

/// Every adapter this build can reach (after `WGPU_BACKEND`), described.
pub fn list_adapters() -> Vec<String> {
    let instance = instance();
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
        .iter()
        .map(|a| describe(&a.get_info()))
        .collect()
}

/// Compute shaders, WG-wide workgroups, the storage buffers the widest kernel binds and 16 KiB of
/// workgroup memory (`pixel_sort`): an adapter without them (a GL adapter without compute, say)
/// is passed over rather than failing later.
fn can_run_the_kernels(a: &wgpu::Adapter) -> bool {
    let l = a.limits();
    a.get_downlevel_capabilities().flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
        && l.max_storage_buffers_per_shader_stage >= MAX_STORAGE_BINDINGS
        && l.max_compute_invocations_per_workgroup >= WG
        && l.max_compute_workgroup_size_x >= WG
        && l.max_compute_workgroup_storage_size >= 16384
}

impl GpuDevice {
    /// Open the best adapter that `need` accepts. `Ok(None)` when there is none (the caller
    /// decides whether that is an error); `Err` when an adapter was found but would not open.
    pub fn open(need: Need) -> Result<Option<GpuDevice>> {
        let instance = instance();
        let wanted = std::env::var("WGPU_ADAPTER_NAME").ok().map(|s| s.to_lowercase());
        let power = wgpu::PowerPreference::from_env();
        let mut adapters: Vec<wgpu::Adapter> =
            pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()))
                .into_iter()
                .filter(|a| {
                    let info = a.get_info();
                    let name_ok =
                        wanted.as_ref().is_none_or(|w| info.name.to_lowercase().contains(w));
                    name_ok
                        && (need == Need::Any || info.device_type != wgpu::DeviceType::Cpu)
                        && can_run_the_kernels(a)
                })
                .collect();
        adapters.sort_by_key(|a| rank(a.get_info().device_type, power));
        let Some(adapter) = adapters.into_iter().next() else {
            return Ok(None);
        };
        let info = adapter.get_info();
        // The adapter's own limits: lavapipe's storage bindings (128 MiB) and a data-centre
        // GPU's (up to 4 GiB) both go as far as the hardware allows.
        let limits = adapter.limits();
        let desc = wgpu::DeviceDescriptor {
            label: Some("rotorcast"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc)).map_err(|e| {
            Error::Runtime(format!("gpu: adapter {} would not open a device: {e}", describe(&info)))
        })?;
        let lost = Arc::new(Mutex::new(None));
        let flag = Arc::clone(&lost);
        device.set_device_lost_callback(move |reason, msg| {
            if let Ok(mut f) = flag.lock() {
                *f = Some(format!("{reason:?}: {msg}"));
            }
        });
        // Errors outside an error scope must not abort the process; every batch runs inside
        // scopes (see `stages`), so this only records.
        device.on_uncaptured_error(Arc::new(|e: wgpu::Error| eprintln!("rotorcast: gpu: {e}")));
        Ok(Some(GpuDevice { device, queue, info, limits, lost }))
    }

    /// `Err` once the device has been lost.
    pub fn check_lost(&self) -> Result<()> {
        match self.lost.lock().ok().and_then(|f| f.clone()) {
            Some(why) => {
                Err(Error::Runtime(format!("gpu: device {} lost ({why})", describe(&self.info))))
            }
            None => Ok(()),
        }
    }

    /// Block until submission `index` (and every one before it) has finished.
    pub fn wait_for(&self, index: wgpu::SubmissionIndex) -> Result<()> {
        let wait = wgpu::PollType::Wait { submission_index: Some(index), timeout: None };
        self.device.poll(wait).map_err(|e| {
            Error::Runtime(format!("gpu: waiting for {}: {e}", describe(&self.info)))
        })?;
        self.check_lost()
    }

    /// Block until the queue is idle.
    pub fn wait(&self) -> Result<()> {
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| {
            Error::Runtime(format!("gpu: waiting for {}: {e}", describe(&self.info)))
        })?;
        self.check_lost()
    }
}
