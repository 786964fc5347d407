//! What every kernel's dispatcher needs: its compiled pipelines, buffers sized against the
//! adapter's limits, bind groups, the read-back of results, and wgpu's errors captured as
//! [`GpuError`]s instead of its default panic.

use wgpu::util::DeviceExt;

use super::device::Gpu;
use super::error::GpuError;
use super::precision::Precision;

/// Compiles the WGSL `source` (in `precision`) and makes one compute pipeline per entry point, in
/// the order given; f64 is refused where the adapter does not compute in it.
pub(super) fn pipelines<const N: usize>(
    gpu: &Gpu,
    label: &str,
    source: &str,
    precision: Precision,
    entries: [&str; N],
) -> Result<[wgpu::ComputePipeline; N], GpuError> {
    if precision == Precision::F64 && !gpu.f64 {
        return Err(GpuError::NoF64 { adapter: gpu.adapter.clone() });
    }
    let module = gpu.device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(precision.source(source).into()),
    });
    Ok(entries.map(|entry| {
        gpu.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        })
    }))
}

/// A read-only storage buffer holding `contents`.
pub(super) fn storage(
    gpu: &Gpu,
    label: &str,
    contents: &[u8],
    what: &'static str,
) -> Result<wgpu::Buffer, GpuError> {
    check_size(gpu, contents.len() as u64, what)?;
    Ok(gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents,
        usage: wgpu::BufferUsages::STORAGE,
    }))
}

/// A storage buffer of `size` bytes that the kernels write and the CPU reads back.
pub(super) fn output(
    gpu: &Gpu,
    label: &str,
    size: u64,
    what: &'static str,
) -> Result<wgpu::Buffer, GpuError> {
    check_size(gpu, size, what)?;
    Ok(gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    }))
}

/// A uniform buffer of sizes and counts (the kernels' `Sizes`, padded to 16 bytes).
pub(super) fn uniform(gpu: &Gpu, label: &str, values: &[u32]) -> wgpu::Buffer {
    let mut padded = values.to_vec();
    padded.resize(values.len().div_ceil(4).max(1) * 4, 0);
    gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::cast_slice(&padded),
        usage: wgpu::BufferUsages::UNIFORM,
    })
}

fn check_size(gpu: &Gpu, size: u64, what: &'static str) -> Result<(), GpuError> {
    let allowed = gpu.limits.max_storage_buffer_binding_size.min(gpu.limits.max_buffer_size);
    if size > allowed {
        return Err(GpuError::TooLarge { what, needed: size, allowed });
    }
    Ok(())
}

/// The bind group of `pipeline` with each (binding, buffer).
pub(super) fn bind(
    gpu: &Gpu,
    pipeline: &wgpu::ComputePipeline,
    entries: &[(u32, &wgpu::Buffer)],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry<'_>> = entries
        .iter()
        .map(|&(binding, buffer)| wgpu::BindGroupEntry { binding, resource: buffer.as_entire_binding() })
        .collect();
    gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

/// A command encoder with one compute pass that dispatches each (pipeline, bind group, (x, y)
/// workgroups) in turn.
pub(super) fn dispatch(
    gpu: &Gpu,
    steps: &[(&wgpu::ComputePipeline, &wgpu::BindGroup, (u32, u32))],
) -> wgpu::CommandEncoder {
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        for &(pipeline, group, (x, y)) in steps {
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(x, y, 1);
        }
    }
    encoder
}

/// One dispatch of `pipeline` over (x, y) workgroups, then `result` read back.
pub(super) fn run(
    gpu: &Gpu,
    precision: Precision,
    pipeline: &wgpu::ComputePipeline,
    group: &wgpu::BindGroup,
    grid: (u32, u32),
    result: &wgpu::Buffer,
) -> Result<Vec<f64>, GpuError> {
    read(gpu, precision, dispatch(gpu, &[(pipeline, group, grid)]), result)
}

/// Submits `encoder` with a copy of `result` into a mappable buffer, and reads it as floats.
pub(super) fn read(
    gpu: &Gpu,
    precision: Precision,
    encoder: wgpu::CommandEncoder,
    result: &wgpu::Buffer,
) -> Result<Vec<f64>, GpuError> {
    Ok(precision.decode(&read_bytes(gpu, encoder, result)?))
}

/// Submits `encoder` with a copy of `result` into a mappable buffer, and reads its bytes.
pub(super) fn read_bytes(
    gpu: &Gpu,
    mut encoder: wgpu::CommandEncoder,
    result: &wgpu::Buffer,
) -> Result<Vec<u8>, GpuError> {
    let size = result.size();
    let staging = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    encoder.copy_buffer_to_buffer(result, 0, &staging, 0, size);
    gpu.queue.submit([encoder.finish()]);
    let (sender, receiver) = std::sync::mpsc::channel();
    staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = sender.send(r);
    });
    gpu.wait()?;
    receiver
        .recv()
        .map_err(|e| GpuError::Readback(e.to_string()))?
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    let bytes = staging.slice(..).get_mapped_range().map_err(|e| GpuError::Readback(e.to_string()))?.to_vec();
    staging.unmap();
    Ok(bytes)
}

/// The ranges of `len` items in dispatches of at most `batch`.
pub(super) fn batches(len: usize, batch: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    (0..len).step_by(batch).map(move |start| start..(start + batch).min(len))
}

/// Captures the device's out-of-memory and validation errors of a stretch of work, so that they
/// come back as errors instead of wgpu's default panic.
pub(super) struct ErrorScope {
    memory: wgpu::ErrorScopeGuard,
    validation: wgpu::ErrorScopeGuard,
}

impl ErrorScope {
    pub(super) fn push(gpu: &Gpu) -> Self {
        let memory = gpu.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        Self { memory, validation }
    }

    pub(super) fn pop(self) -> Result<(), GpuError> {
        let validation = pollster::block_on(self.validation.pop());
        let memory = pollster::block_on(self.memory.pop());
        // wgpu's messages run over several lines; the user gets one.
        let one_line = |e: wgpu::Error| {
            e.to_string().lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(": ")
        };
        match (memory, validation) {
            (Some(e), _) => Err(GpuError::OutOfMemory(one_line(e))),
            (None, Some(e)) => Err(GpuError::Refused(one_line(e))),
            (None, None) => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::batches;

    #[test]
    fn batches_cover_every_item_once_in_order() {
        let ranges: Vec<_> = batches(10, 4).collect();
        assert_eq!(ranges, [0..4, 4..8, 8..10]);
        assert_eq!(batches(8, 4).collect::<Vec<_>>(), [0..4, 4..8]);
        assert_eq!(batches(0, 4).count(), 0);
    }
}
