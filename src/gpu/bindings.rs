//! Bind group layouts and bind groups, both built from the entry points' binding lists in
//! [`super::interface`]: a kernel's layout is exactly what it declares, and a bind group that
//! lacks one of its bindings is an error naming both, not a silent empty buffer.

use super::interface::{Access, Binding, EntryPoint, ALL_BINDINGS};
use super::pool::padded;
use crate::error::{Error, Result};

/// The layout of one entry point's bind group.
pub fn layout(device: &wgpu::Device, entry: &EntryPoint) -> wgpu::BindGroupLayout {
    let entries: Vec<wgpu::BindGroupLayoutEntry> = entry
        .uses
        .iter()
        .map(|&(b, access)| wgpu::BindGroupLayoutEntry {
            binding: b.number,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: match access {
                    Access::Uniform => wgpu::BufferBindingType::Uniform,
                    Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                    Access::ReadWrite | Access::Atomic => {
                        wgpu::BufferBindingType::Storage { read_only: false }
                    }
                },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        })
        .collect();
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(entry.name),
        entries: &entries,
    })
}

/// A group's buffers by binding number; each dispatch's bind group takes what its kernel uses.
#[derive(Clone, Copy)]
pub struct BindingTable<'a>([Option<(&'a wgpu::Buffer, u64, u64)>; ALL_BINDINGS.len()]);

impl Default for BindingTable<'_> {
    fn default() -> Self {
        BindingTable([None; ALL_BINDINGS.len()])
    }
}

impl<'a> BindingTable<'a> {
    /// Binding `b`: the first `bytes` of `buffer`.
    pub fn with(self, b: Binding, buffer: &'a wgpu::Buffer, bytes: u64) -> Self {
        self.at(b, buffer, 0, bytes)
    }

    /// Binding `b`: `bytes` of `buffer` from `offset`.
    pub fn at(mut self, b: Binding, buffer: &'a wgpu::Buffer, offset: u64, bytes: u64) -> Self {
        self.0[b.number as usize] = Some((buffer, offset, bytes));
        self
    }

    /// The bind group of `entry` on `layout`.
    pub fn bind(
        &self,
        device: &wgpu::Device,
        entry: &EntryPoint,
        layout: &wgpu::BindGroupLayout,
    ) -> Result<wgpu::BindGroup> {
        let entries = entry
            .uses
            .iter()
            .map(|&(b, _)| {
                let (buffer, offset, bytes) = self.0[b.number as usize].ok_or_else(|| {
                    Error::Runtime(format!(
                        "gpu: kernel {} binds {} (binding {}), which the host did not provide",
                        entry.name, b.name, b.number
                    ))
                })?;
                let size = std::num::NonZeroU64::new(padded(bytes));
                Ok(wgpu::BindGroupEntry {
                    binding: b.number,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer,
                        offset,
                        size,
                    }),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(entry.name),
            layout,
            entries: &entries,
        }))
    }
}
