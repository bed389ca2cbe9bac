//! The compute kernels: one pipeline per entry point of `shaders/`, each with the explicit
//! layout of its bindings, and what one dispatch of it does in parallel (for `bench`).

use super::bindings;
use super::device::{describe, GpuDevice};
use super::interface::EntryPoint;
use super::shaders::{self, Stage};
use crate::error::{Error, Result};

/// Every kernel, in dispatch order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    FreqMap,
    ScanReduce,
    ScanTop,
    ScanDown,
    SortCount,
    SortScatter,
    ThresholdStats,
    ThresholdHist,
    ThresholdSelect,
    PeriodHist,
    RotorHist,
    BurstIntervals,
    CompactIntervals,
}

impl Kernel {
    pub const ALL: [Kernel; 13] = [
        Kernel::FreqMap,
        Kernel::ScanReduce,
        Kernel::ScanTop,
        Kernel::ScanDown,
        Kernel::SortCount,
        Kernel::SortScatter,
        Kernel::ThresholdStats,
        Kernel::ThresholdHist,
        Kernel::ThresholdSelect,
        Kernel::PeriodHist,
        Kernel::RotorHist,
        Kernel::BurstIntervals,
        Kernel::CompactIntervals,
    ];

    /// Its stage file and entry point.
    pub fn stage(self) -> (Stage, &'static str) {
        use Kernel::*;
        match self {
            FreqMap => (shaders::FREQ_MAP, "freq_map"),
            ScanReduce => (shaders::SCAN, "scan_reduce"),
            ScanTop => (shaders::SCAN, "scan_top"),
            ScanDown => (shaders::SCAN, "scan_down"),
            SortCount => (shaders::PIXEL_SORT, "sort_count"),
            SortScatter => (shaders::PIXEL_SORT, "sort_scatter"),
            ThresholdStats => (shaders::THRESHOLD, "threshold_stats"),
            ThresholdHist => (shaders::THRESHOLD, "threshold_hist"),
            ThresholdSelect => (shaders::THRESHOLD, "threshold_select"),
            PeriodHist => (shaders::PERIOD_HIST, "period_hist"),
            RotorHist => (shaders::PERIOD_HIST, "rotor_hist"),
            BurstIntervals => (shaders::BURST_INTERVALS, "burst_intervals"),
            CompactIntervals => (shaders::BURST_INTERVALS, "compact_intervals"),
        }
    }

    /// The entry point's name in `shaders/`.
    pub fn name(self) -> &'static str {
        self.stage().1
    }

    /// Its binding list.
    pub fn entry(self) -> &'static EntryPoint {
        let (stage, name) = self.stage();
        stage.entry(name).expect("every kernel names an entry point of its stage")
    }

    /// Whether one invocation walks a whole map cell (its chain is the cell's events).
    pub fn walks_cells(self) -> bool {
        matches!(self, Kernel::PeriodHist | Kernel::RotorHist | Kernel::BurstIntervals)
    }
}

/// What the dispatches of one kernel did, summed over a run: how parallel it was.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct KernelWork {
    pub dispatches: u64,
    pub workgroups: u64,
    /// Items the dispatches covered: event slots, map cells, elements or histogram bins.
    pub items: u64,
    /// The longest serial chain: items one invocation takes one after another (for the cell
    /// walks, the longest cell's events; measured only when profiling).
    pub longest_chain: u64,
}

impl KernelWork {
    pub fn add(&mut self, o: &KernelWork) {
        self.dispatches += o.dispatches;
        self.workgroups += o.workgroups;
        self.items += o.items;
        self.longest_chain = self.longest_chain.max(o.longest_chain);
    }
}

/// A kernel's pipeline and the layout its bind groups use.
pub struct Pipeline {
    pub kernel: Kernel,
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
}

/// Every kernel's pipeline, indexed by [`Kernel`].
pub struct Pipelines(Vec<Pipeline>);

impl Pipelines {
    /// Compile every stage and build its pipelines.
    pub fn build(dev: &GpuDevice) -> Result<Pipelines> {
        let d = &dev.device;
        let scope = d.push_error_scope(wgpu::ErrorFilter::Validation);
        let modules: Vec<(&str, wgpu::ShaderModule)> = shaders::STAGES
            .iter()
            .map(|s| (s.file, d.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(s.file), source: wgpu::ShaderSource::Wgsl(s.full_source().into()) })))
            .collect();
        let pipes = Kernel::ALL
            .iter()
            .map(|&kernel| {
                let (stage, entry) = kernel.stage();
                let module = &modules.iter().find(|(f, _)| *f == stage.file).expect("every stage is compiled").1;
                let layout = bindings::layout(d, kernel.entry());
                let pl = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some(entry), bind_group_layouts: &[Some(&layout)], immediate_size: 0 });
                let pipeline = d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: Some(&pl),
                    module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                });
                Pipeline { kernel, pipeline, layout }
            })
            .collect();
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Runtime(format!("gpu: building the pipelines on {}: {e}", describe(&dev.info))));
        }
        Ok(Pipelines(pipes))
    }

    pub fn get(&self, k: Kernel) -> &Pipeline {
        &self.0[k as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::Kernel;
    use crate::gpu::interface::{Access, MAX_STORAGE_BINDINGS};

    #[test]
    fn no_kernel_binds_more_storage_buffers_than_the_adapter_check_asks_for() {
        for k in Kernel::ALL {
            let storage = k.entry().uses.iter().filter(|(_, a)| *a != Access::Uniform).count() as u32;
            assert!(storage <= MAX_STORAGE_BINDINGS, "{}: {storage} storage buffers", k.name());
        }
    }
}
