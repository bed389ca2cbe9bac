//! Recording a group's dispatches: each step's bind group and grid, what it covers (for
//! `bench`), and one submission for all of them (or, profiling, one each, timed).

use super::GpuStages;
use crate::error::Result;
use crate::gpu::bindings::BindingTable;
use crate::gpu::interface::{WALK_SEGMENT, WG};
use crate::gpu::kernels::{Kernel, KernelWork};
use std::time::{Duration, Instant};

/// One recorded dispatch: its kernel, bind group, workgroup grid and what it covers.
pub(super) struct Step {
    pub(super) kernel: Kernel,
    pub(super) group: wgpu::BindGroup,
    pub(super) grid: (u32, u32),
    pub(super) work: KernelWork,
}

impl GpuStages {
    pub(super) fn step(
        &self,
        kernel: Kernel,
        table: &BindingTable,
        grid_of: u64,
        items: u64,
        chain: u64,
    ) -> Result<Step> {
        let p = self.pipes.get(kernel);
        let group = table.bind(&self.dev.device, kernel.entry(), &p.layout)?;
        Ok(Step {
            kernel,
            group,
            grid: grid(grid_of),
            work: KernelWork { dispatches: 1, workgroups: grid_of, items, longest_chain: chain },
        })
    }

    /// A cell walk's two dispatches: one invocation per cell for each cell's first piece
    /// (`cells`), one per cut of `sorted` for the pieces that start inside a cell (`cuts`).
    pub(super) fn walk_steps(
        &self,
        kernel: Kernel,
        cells: &BindingTable,
        cuts: &BindingTable,
        n_cells: u64,
        n_events: u64,
        chain: u64,
    ) -> Result<[Step; 2]> {
        let n_cuts = n_events.saturating_sub(1) / WALK_SEGMENT as u64;
        Ok([
            self.step(kernel, cells, n_cells.div_ceil(WG as u64), n_cells, chain)?,
            self.step(kernel, cuts, n_cuts.div_ceil(WG as u64), n_cuts, chain)?,
        ])
    }

    /// The host time of a group's uploads since `t`. Uploads are queued with the group's work
    /// and need no wait of their own; profiling waits for them, to time them apart.
    pub(super) fn upload_time(&self, t: Instant) -> Result<Duration> {
        if self.profiling() {
            self.dev.queue.submit([]);
            self.dev.wait()?;
        }
        Ok(t.elapsed())
    }

    /// Record `steps` into `enc`, which the read-back submits with its copies (one wait for
    /// both); profiling, submit each step alone, wait for it and time it, and hand back a fresh
    /// encoder and the compute time.
    pub(super) fn run_steps(
        &self,
        enc: wgpu::CommandEncoder,
        steps: &[Step],
    ) -> Result<(wgpu::CommandEncoder, Duration)> {
        let record = |enc: &mut wgpu::CommandEncoder, steps: &[Step]| {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rpm stages"),
                timestamp_writes: None,
            });
            for s in steps {
                if s.grid.0 > 0 {
                    pass.set_pipeline(&self.pipes.get(s.kernel).pipeline);
                    pass.set_bind_group(0, &s.group, &[]);
                    pass.dispatch_workgroups(s.grid.0, s.grid.1, 1);
                }
            }
        };
        let queue = &self.dev.queue;
        self.add_timings(|t| {
            for s in steps {
                t.work[s.kernel as usize].add(&s.work);
            }
        });
        if self.profiling() {
            queue.submit([enc.finish()]);
            let mut total = self.wait_timed()?;
            for s in steps {
                let mut enc = self.dev.device.create_command_encoder(&Default::default());
                record(&mut enc, std::slice::from_ref(s));
                queue.submit([enc.finish()]);
                let dt = self.wait_timed()?;
                total += dt;
                self.add_timings(|t| t.kernels[s.kernel as usize] += dt);
            }
            Ok((self.dev.device.create_command_encoder(&Default::default()), total))
        } else {
            let mut enc = enc;
            record(&mut enc, steps);
            Ok((enc, Duration::ZERO))
        }
    }
}

/// `groups` workgroups as a grid `(x, y)` with `x ≤ 65 535` and as few spare workgroups as it
/// takes (the kernels index them as `wid.y · nwg.x + wid.x`, and those past `groups` do nothing).
pub(super) fn grid(groups: u64) -> (u32, u32) {
    if groups == 0 {
        return (0, 0);
    }
    let y = groups.div_ceil(65_535);
    (groups.div_ceil(y) as u32, y as u32)
}

#[cfg(test)]
mod tests {
    use super::grid;

    #[test]
    fn grids_cover_the_workgroups_with_fewer_spare_than_rows() {
        assert_eq!(grid(0), (0, 0));
        assert_eq!(grid(1), (1, 1));
        assert_eq!(grid(65_535), (65_535, 1));
        assert_eq!(grid(65_536), (32_768, 2));
        for g in [2u64, 4_095, 65_537, 131_071, 200_000, 1 << 24, (1 << 24) + 3] {
            let (x, y) = grid(g);
            let covered = x as u64 * y as u64;
            assert!(x <= 65_535 && covered >= g && covered - g < y as u64, "{g}: {x} x {y}");
        }
    }
}
