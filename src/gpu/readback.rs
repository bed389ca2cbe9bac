//! Reading results back: the parts a group asks for are copied into one staging buffer, mapped
//! once, and handed out by name; asking for a part that was not read back is an error.

use super::device::{describe, GpuDevice};
use super::pool::{padded, Slot};
use crate::error::{Error, Result};
use std::time::{Duration, Instant};

/// What a group can read back.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    Thr,
    Hist,
    TooLong,
    Map,
    Offsets,
    Sorted,
    ThrRefined,
    IntervalCount,
    IntervalsCompact,
    RotorHist,
    /// The detector's frequency map.
    DetectState,
    DetectSlots,
    DetectFlags,
    DetectPeriods,
}

/// The parts read back, as `u32`s.
#[derive(Debug, Default)]
pub struct Readback(Vec<(Part, Vec<u32>)>);

impl Readback {
    /// Part `p`, once.
    pub fn take(&mut self, p: Part) -> Result<Vec<u32>> {
        let at = self
            .0
            .iter()
            .position(|(q, _)| *q == p)
            .ok_or_else(|| Error::Runtime(format!("gpu: the read-back has no {p:?} part")))?;
        Ok(self.0.swap_remove(at).1)
    }

    /// Part `p` as rows of four.
    pub fn take_quads(&mut self, p: Part) -> Result<Vec<[u32; 4]>> {
        Ok(self.take(p)?.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect())
    }
}

/// How long a read-back waited for the device (the work recorded before it included) and how
/// long it took to copy the mapped results out.
#[derive(Clone, Copy, Debug, Default)]
pub struct ReadbackTimes {
    pub wait: Duration,
    pub copy_out: Duration,
}

/// Append copies of `parts` (what, buffer, bytes) into the staging buffer to `enc` (which may
/// hold the group's dispatches: one submission and one wait for both), submit, map, and
/// return them.
pub fn read_back(
    dev: &GpuDevice,
    staging: &mut Slot,
    enc: wgpu::CommandEncoder,
    parts: &[(Part, &wgpu::Buffer, u64)],
) -> Result<(Readback, ReadbackTimes)> {
    // The wait from the submission on: a software adapter may run the work inside it.
    let t = Instant::now();
    let (out, times) = submit_read_back(dev, staging, enc, parts).wait(dev)?;
    Ok((out, ReadbackTimes { wait: t.elapsed() - times.copy_out, ..times }))
}

/// A read-back submitted with the work before it and not waited for yet: the host may upload
/// and submit the next group meanwhile (into other buffers).
pub struct PendingReadback {
    staging: wgpu::Buffer,
    /// Each part's offset in the staging buffer and its bytes.
    layout: Vec<(Part, u64, u64)>,
    total: u64,
    index: wgpu::SubmissionIndex,
    mapped: std::sync::mpsc::Receiver<std::result::Result<(), wgpu::BufferAsyncError>>,
}

/// [`read_back`] up to the submission and the mapping request.
pub fn submit_read_back(
    dev: &GpuDevice,
    staging: &mut Slot,
    mut enc: wgpu::CommandEncoder,
    parts: &[(Part, &wgpu::Buffer, u64)],
) -> PendingReadback {
    let align = |b: u64| b.div_ceil(256) * 256;
    let total: u64 = parts.iter().map(|&(_, _, b)| align(b)).sum();
    let staging = staging.get(&dev.device, total, dev.limits.max_buffer_size).clone();
    let mut at = 0;
    let mut layout = Vec::with_capacity(parts.len());
    for &(p, buf, bytes) in parts {
        if bytes > 0 {
            enc.copy_buffer_to_buffer(buf, 0, &staging, at, bytes);
        }
        layout.push((p, at, bytes));
        at += align(bytes);
    }
    let index = dev.queue.submit([enc.finish()]);
    let (tx, mapped) = std::sync::mpsc::channel();
    staging.slice(..padded(total)).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    PendingReadback { staging, layout, total, index, mapped }
}

impl PendingReadback {
    /// Wait for this submission (not for any submitted after it) and copy the parts out.
    pub fn wait(self, dev: &GpuDevice) -> Result<(Readback, ReadbackTimes)> {
        let t = Instant::now();
        dev.wait_for(self.index)?;
        self.mapped
            .recv()
            .map_err(|_| Error::Runtime("gpu: the read-back mapping never completed".into()))?
            .map_err(|e| {
                Error::Runtime(format!(
                    "gpu: mapping the read-back buffer on {}: {e}",
                    describe(&dev.info)
                ))
            })?;
        let wait = t.elapsed();
        let t = Instant::now();
        let mut out = Readback::default();
        {
            let view = self
                .staging
                .slice(..padded(self.total))
                .get_mapped_range()
                .map_err(|e| Error::Runtime(format!("gpu: reading the mapped buffer: {e}")))?;
            for &(p, at, bytes) in &self.layout {
                let (a, b) = (at as usize, (at + bytes) as usize);
                out.0.push((p, bytemuck::pod_collect_to_vec::<u8, u32>(&view[a..b])));
            }
        }
        self.staging.unmap();
        Ok((out, ReadbackTimes { wait, copy_out: t.elapsed() }))
    }
}
