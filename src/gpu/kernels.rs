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
    JobTake,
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
    DetectWalk,
}

impl Kernel {
    pub const ALL: [Kernel; 15] = [
        Kernel::JobTake,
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
        Kernel::DetectWalk,
    ];

    /// Each kernel's stage and entry point, in [`Kernel::ALL`] order (the entry points are
    /// indexed when compiling, so a wrong index does not build).
    const TABLE: [(Stage, &'static EntryPoint); 15] = {
        use shaders::*;
        [
            (JOB_TAKE, &JOB_TAKE.entry_points[0]),
            (FREQ_MAP, &FREQ_MAP.entry_points[0]),
            (SCAN, &SCAN.entry_points[0]),
            (SCAN, &SCAN.entry_points[1]),
            (SCAN, &SCAN.entry_points[2]),
            (PIXEL_SORT, &PIXEL_SORT.entry_points[0]),
            (PIXEL_SORT, &PIXEL_SORT.entry_points[1]),
            (THRESHOLD, &THRESHOLD.entry_points[0]),
            (THRESHOLD, &THRESHOLD.entry_points[1]),
            (THRESHOLD, &THRESHOLD.entry_points[2]),
            (PERIOD_HIST, &PERIOD_HIST.entry_points[0]),
            (PERIOD_HIST, &PERIOD_HIST.entry_points[1]),
            (BURST_INTERVALS, &BURST_INTERVALS.entry_points[0]),
            (BURST_INTERVALS, &BURST_INTERVALS.entry_points[1]),
            (DETECT_FREQ_MAP, &DETECT_FREQ_MAP.entry_points[0]),
        ]
    };

    /// Its stage file.
    pub fn stage(self) -> Stage {
        Self::TABLE[self as usize].0
    }

    /// Its entry point: name in `shaders/` and binding list.
    pub fn entry(self) -> &'static EntryPoint {
        Self::TABLE[self as usize].1
    }

    /// The entry point's name in `shaders/`.
    pub fn name(self) -> &'static str {
        self.entry().name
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
        // Each stage compiled once, when its first kernel needs it.
        let mut modules: std::collections::HashMap<&str, wgpu::ShaderModule> =
            std::collections::HashMap::new();
        let pipes = Kernel::ALL
            .iter()
            .map(|&kernel| {
                let (stage, entry) = (kernel.stage(), kernel.name());
                let module = modules.entry(stage.file).or_insert_with(|| {
                    d.create_shader_module(wgpu::ShaderModuleDescriptor {
                        label: Some(stage.file),
                        source: wgpu::ShaderSource::Wgsl(stage.full_source().into()),
                    })
                });
                let layout = bindings::layout(d, kernel.entry());
                let pl = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some(entry),
                    bind_group_layouts: &[Some(&layout)],
                    immediate_size: 0,
                });
                let pipeline = d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: Some(&pl),
                    module: &*module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                });
                Pipeline { kernel, pipeline, layout }
            })
            .collect();
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Runtime(format!(
                "gpu: building the pipelines on {}: {e}",
                describe(&dev.info)
            )));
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
    fn every_kernel_is_a_distinct_entry_point_of_its_stage() {
        for (i, k) in Kernel::ALL.iter().enumerate() {
            assert_eq!(*k as usize, i, "Kernel::ALL order");
            assert_eq!(
                k.stage().entry(k.name()).map(|e| e.uses),
                Some(k.entry().uses),
                "{}",
                k.name()
            );
            assert!(Kernel::ALL[..i].iter().all(|o| o.name() != k.name()), "{} twice", k.name());
        }
    }

    #[test]
    fn no_kernel_binds_more_storage_buffers_than_the_adapter_check_asks_for() {
        for k in Kernel::ALL {
            let storage =
                k.entry().uses.iter().filter(|(_, a)| *a != Access::Uniform).count() as u32;
            assert!(storage <= MAX_STORAGE_BINDINGS, "{}: {storage} storage buffers", k.name());
        }
    }
}
