//! `--backend auto|gpu|cpu`: where the RPM stages run, chosen once per command and announced on
//! stderr (`rpm: CPU stages, …` or `rpm: GPU stages, adapter: NAME (BACKEND, DEVICE TYPE)`).

use super::{Backend, GlobalOpts, GpuTake};
use crate::error::{Error, Result};
use crate::gpu::{GpuStages, Need};
use crate::rpm::{
    BatchStages, CpuStages, JobBatch, RpmConfig, RpmEstimate, RpmMethod, StartedBatch,
};

/// The stages a command runs its RPM jobs on.
pub enum Stages {
    Cpu(CpuStages),
    Gpu(Box<GpuStages>),
}

impl BatchStages for Stages {
    fn process(
        &self,
        batch: &JobBatch,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Vec<RpmEstimate>> {
        self.inner().process(batch, cfg, method)
    }

    fn batch_size(&self) -> Option<(usize, usize)> {
        self.inner().batch_size()
    }

    fn job_ranges(&self) -> bool {
        self.inner().job_ranges()
    }

    fn start(
        &self,
        batch: &JobBatch,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Option<StartedBatch>> {
        self.inner().start(batch, cfg, method)
    }

    fn finish(
        &self,
        batch: &JobBatch,
        started: Option<StartedBatch>,
        cfg: &RpmConfig,
        method: RpmMethod,
    ) -> Result<Vec<RpmEstimate>> {
        self.inner().finish(batch, started, cfg, method)
    }
}

impl Stages {
    /// The stages themselves.
    fn inner(&self) -> &dyn BatchStages {
        match self {
            Stages::Cpu(c) => c,
            Stages::Gpu(g) => &**g,
        }
    }

    pub fn gpu(&self) -> Option<&GpuStages> {
        match self {
            Stages::Gpu(g) => Some(g),
            Stages::Cpu(_) => None,
        }
    }

    /// One line naming the path, for stderr and for reports.
    pub fn describe(&self) -> String {
        match self {
            Stages::Cpu(_) => format!("CPU stages, {} threads", rayon::current_num_threads()),
            Stages::Gpu(g) => {
                let l = g.limits();
                format!(
                    "GPU stages, adapter: {} (largest binding {} MiB, buffer {} MiB), {}",
                    g.adapter(),
                    l.max_storage_buffer_binding_size >> 20,
                    l.max_buffer_size >> 20,
                    g.describe_batches()
                )
            }
        }
    }
}

/// What wgpu was asked to look at, for the "no adapter" message.
fn looked_for() -> String {
    let mut what = "Vulkan, Metal and DX12 adapters".to_string();
    for var in ["WGPU_BACKEND", "WGPU_ADAPTER_NAME"] {
        if let Ok(v) = std::env::var(var) {
            what.push_str(&format!("; {var}={v}"));
        }
    }
    what
}

/// Open the stages `--backend` asks for. `cpu` never touches wgpu; `auto` takes a hardware
/// adapter when there is one and the CPU otherwise; `gpu` takes any adapter, software ones
/// included, and is an error (exit 1) when there is none.
pub fn open_stages(g: &GlobalOpts) -> Result<Stages> {
    let sized = |s: GpuStages| {
        let s = match g.gpu_take {
            GpuTake::Auto => s,
            GpuTake::Device => s.with_job_ranges(true),
            GpuTake::Host => s.with_job_ranges(false),
        };
        Box::new(match g.batch_events {
            Some(n) => s.with_batch_events(n),
            None => s,
        })
    };
    let stages = match g.backend {
        Backend::Cpu => Stages::Cpu(CpuStages),
        Backend::Auto => match GpuStages::open(Need::Hardware) {
            Ok(Some(s)) => Stages::Gpu(sized(s)),
            Ok(None) => Stages::Cpu(CpuStages),
            // `auto` promises a result: an adapter that fails to open leaves the CPU path.
            Err(e) => {
                if !g.quiet {
                    eprintln!("rpm: {e}; using the CPU stages");
                }
                Stages::Cpu(CpuStages)
            }
        },
        Backend::Gpu => match GpuStages::open(Need::Any)? {
            Some(s) => Stages::Gpu(sized(s)),
            None => {
                return Err(Error::Runtime(format!(
                    "--backend gpu: no GPU adapter found (looked for {}); install a Vulkan driver \
                     (mesa-vulkan-drivers gives the lavapipe software adapter) or use --backend cpu",
                    looked_for()
                )))
            }
        },
    };
    if !g.quiet {
        let why = if g.backend == Backend::Auto && stages.gpu().is_none() {
            " (no hardware GPU adapter)"
        } else {
            ""
        };
        eprintln!("rpm: {}{why}", stages.describe());
        let loops = if crate::rpm::jobs::box_filter::vector_loops() {
            "AVX-512 loops"
        } else {
            "scalar loops"
        };
        eprintln!("rpm: job building on the CPU, {loops}");
    }
    Ok(stages)
}
