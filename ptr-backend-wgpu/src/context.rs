//! The process-wide wgpu context: adapter, device and queue (initialised lazily, once), the pipeline
//! cache keyed by kernel name + parameters, and the one launch path every kernel goes through
//! (per-op info buffer, bind group, dispatch, submit). DESIGN.md section 4.
//!
//! Ops are recorded into one pending command encoder and submitted in batches (every
//! `MAX_BATCH` ops, and before any read-back or `sync`). `queue.write_buffer` (info buffers,
//! uploads) lands at the start of the next submit, i.e. before the pending ops: that is safe because
//! the pending batch holds every buffer it binds, so none of them can return to the pool and be
//! handed to an upload until the batch is submitted.

use crate::pool::{BufferPool, PooledBuffer};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};
use thiserror::Error;

/// Why no wgpu context could be created.
#[derive(Clone, Debug, Error)]
pub enum WgpuError {
    #[error(
        "ptr-backend-wgpu: no GPU adapter found ({0}). Install a GPU driver (Vulkan, Metal or DX12), \
         or on Linux without a GPU Mesa's CPU Vulkan driver lavapipe: `apt-get install -y mesa-vulkan-drivers`"
    )]
    NoAdapter(String),
    #[error("ptr-backend-wgpu: adapter `{adapter}` refused a device: {reason}")]
    RequestDevice { adapter: String, reason: String },
}

/// A compiled compute pipeline with its bind group layout.
pub(crate) struct Kernel {
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
    pub n_ro: usize,
    pub n_rw: usize,
}

/// Ops recorded but not yet submitted, and the buffers they use.
#[derive(Default)]
struct Pending {
    enc: Option<wgpu::CommandEncoder>,
    keep: Vec<Arc<PooledBuffer>>,
    ops: usize,
}

/// Ops per submit: enough to amortise the submit cost, few enough to keep the GPU fed early.
const MAX_BATCH: usize = 64;

/// Device, queue, adapter description, pipeline cache and buffer pool.
pub(crate) struct Ctx {
    pending: Mutex<Pending>,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: wgpu::AdapterInfo,
    /// The device's `max_storage_buffer_binding_size`.
    pub binding_limit: u64,
    kernels: Mutex<HashMap<String, Arc<Kernel>>>,
    pub pool: BufferPool,
}

static CTX: OnceLock<Result<Arc<Ctx>, WgpuError>> = OnceLock::new();

/// Initialises the context on first use; later calls return the same result.
pub(crate) fn try_ctx() -> Result<&'static Arc<Ctx>, WgpuError> {
    CTX.get_or_init(|| pollster::block_on(init()).map(Arc::new))
        .as_ref()
        .map_err(Clone::clone)
}

/// The context, or a panic with the error that says how to get an adapter.
#[track_caller]
pub(crate) fn ctx() -> &'static Arc<Ctx> {
    match try_ctx() {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    }
}

async fn init() -> Result<Ctx, WgpuError> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        })
        .await
        .map_err(|e| WgpuError::NoAdapter(e.to_string()))?;
    let info = adapter.get_info();
    // Ask for what the adapter offers: large storage buffers matter for big tensors.
    let limits = adapter.limits();
    let binding_limit = limits.max_storage_buffer_binding_size;
    let (device, queue) = adapter
        .request_device(&wgpu::DeviceDescriptor {
            label: Some("ptr-backend-wgpu"),
            required_features: wgpu::Features::empty(),
            required_limits: limits,
            ..Default::default()
        })
        .await
        .map_err(|e| WgpuError::RequestDevice {
            adapter: info.name.clone(),
            reason: e.to_string(),
        })?;
    Ok(Ctx {
        pending: Mutex::new(Pending::default()),
        device,
        queue,
        adapter: info,
        binding_limit,
        kernels: Mutex::new(HashMap::new()),
        pool: BufferPool::default(),
    })
}

impl Ctx {
    /// The cached kernel `key`, compiled from `source()` on first use. Bindings 0..n_ro are
    /// read-only storage buffers (binding 0 is the info buffer), the next n_rw are read-write.
    pub fn kernel(
        &self,
        key: &str,
        n_ro: usize,
        n_rw: usize,
        source: impl FnOnce() -> String,
    ) -> Arc<Kernel> {
        if let Some(k) = self.kernels.lock().expect("kernel cache poisoned").get(key) {
            return k.clone();
        }
        let src = source();
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(key),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
        let entries: Vec<wgpu::BindGroupLayoutEntry> = (0..n_ro + n_rw)
            .map(|i| wgpu::BindGroupLayoutEntry {
                binding: i as u32,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage {
                        read_only: i < n_ro,
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let layout = self
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(key),
                entries: &entries,
            });
        let pl = self
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(key),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(key),
                layout: Some(&pl),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            });
        let k = Arc::new(Kernel {
            pipeline,
            layout,
            n_ro,
            n_rw,
        });
        self.kernels
            .lock()
            .expect("kernel cache poisoned")
            .insert(key.to_string(), k.clone());
        k
    }

    /// A pooled storage buffer of at least `bytes` bytes (contents undefined).
    pub fn alloc(self: &Arc<Self>, bytes: u64) -> Arc<PooledBuffer> {
        Arc::new(self.pool.take(self, bytes))
    }

    /// A pooled buffer holding `data`.
    pub fn upload(self: &Arc<Self>, data: &[u32]) -> Arc<PooledBuffer> {
        let b = self.alloc((data.len() * 4) as u64);
        if !data.is_empty() {
            self.queue
                .write_buffer(b.raw(), 0, bytemuck::cast_slice(data));
        }
        b
    }

    /// Records `kernel` over `groups` workgroups with the info words `info`, read-only `inputs`
    /// and read-write `outputs`.
    pub fn launch(
        self: &Arc<Self>,
        kernel: &Kernel,
        info: &[u32],
        inputs: &[&Arc<PooledBuffer>],
        outputs: &[&Arc<PooledBuffer>],
        groups: [u32; 3],
    ) {
        self.launch_with(kernel, info, inputs, outputs, groups, |_| {});
    }

    /// As `launch`, with `pre` recording commands (buffer copies) before the dispatch.
    pub fn launch_with(
        self: &Arc<Self>,
        kernel: &Kernel,
        info: &[u32],
        inputs: &[&Arc<PooledBuffer>],
        outputs: &[&Arc<PooledBuffer>],
        groups: [u32; 3],
        pre: impl FnOnce(&mut wgpu::CommandEncoder),
    ) {
        assert_eq!(inputs.len() + 1, kernel.n_ro, "kernel input count");
        assert_eq!(outputs.len(), kernel.n_rw, "kernel output count");
        let info_buf = self.upload(if info.is_empty() { &[0] } else { info });
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: info_buf.raw().as_entire_binding(),
        }];
        for (i, b) in inputs.iter().chain(outputs.iter()).enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: i as u32 + 1,
                resource: b.raw().as_entire_binding(),
            });
        }
        let bg = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &kernel.layout,
            entries: &entries,
        });
        let mut keep: Vec<Arc<PooledBuffer>> = vec![info_buf];
        keep.extend(inputs.iter().chain(outputs.iter()).map(|b| Arc::clone(b)));
        self.record(keep, |enc| {
            pre(enc);
            if groups.iter().all(|&g| g > 0) {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
                pass.set_pipeline(&kernel.pipeline);
                pass.set_bind_group(0, &bg, &[]);
                pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
            }
        });
    }

    /// Records commands into the pending batch, keeping `keep` alive until it is submitted.
    fn record(&self, keep: Vec<Arc<PooledBuffer>>, f: impl FnOnce(&mut wgpu::CommandEncoder)) {
        let mut p = self.pending.lock().expect("pending batch poisoned");
        let enc = p.enc.get_or_insert_with(|| {
            self.device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None })
        });
        f(enc);
        p.keep.extend(keep);
        p.ops += 1;
        if p.ops >= MAX_BATCH {
            self.submit(&mut p);
        }
    }

    fn submit(&self, p: &mut Pending) {
        if let Some(enc) = p.enc.take() {
            self.queue.submit([enc.finish()]);
        }
        // Safe to recycle now: later uploads are ordered after this submit.
        p.keep.clear();
        p.ops = 0;
    }

    /// Submits the pending batch.
    pub fn flush(&self) {
        let mut p = self.pending.lock().expect("pending batch poisoned");
        self.submit(&mut p);
    }

    /// Records a copy of the first `bytes` bytes of `src` into `dst`.
    pub fn copy(&self, src: &Arc<PooledBuffer>, dst: &Arc<PooledBuffer>, bytes: u64) {
        if bytes == 0 {
            return;
        }
        self.record(vec![src.clone(), dst.clone()], |enc| {
            enc.copy_buffer_to_buffer(src.raw(), 0, dst.raw(), 0, bytes);
        });
    }

    /// Reads the first `words` 32-bit words of `src` back to the host (submits and blocks).
    pub fn read(&self, src: &Arc<PooledBuffer>, words: usize) -> Vec<u32> {
        if words == 0 {
            return Vec::new();
        }
        let bytes = (words * 4) as u64;
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.record(vec![src.clone()], |enc| {
            enc.copy_buffer_to_buffer(src.raw(), 0, &staging, 0, bytes);
        });
        self.flush();
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.poll_wait();
        rx.recv()
            .expect("ptr-backend-wgpu: map callback dropped")
            .expect("ptr-backend-wgpu: mapping the read-back buffer failed");
        let out = {
            let view = staging
                .get_mapped_range(..)
                .expect("ptr-backend-wgpu: read-back range");
            bytemuck::cast_slice::<u8, u32>(&view).to_vec()
        };
        staging.unmap();
        out
    }

    /// Submits pending work and blocks until all of it is done.
    pub fn wait(&self) {
        self.flush();
        self.poll_wait();
    }

    fn poll_wait(&self) {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .expect("ptr-backend-wgpu: device poll failed");
    }
}

/// Workgroup counts for `n_groups` one-dimensional groups, split over x and y to respect the
/// 65535-per-dimension limit; kernels linearise with `wid.x + wid.y * nwg.x` and bounds-check.
pub(crate) fn grid1d(n_groups: usize) -> [u32; 3] {
    const MAX: usize = 65535;
    if n_groups == 0 {
        return [0, 1, 1];
    }
    let x = n_groups.min(MAX);
    let y = n_groups.div_ceil(x);
    assert!(
        y <= MAX,
        "ptr-backend-wgpu: {n_groups} workgroups exceed the dispatch limit"
    );
    [x as u32, y as u32, 1]
}
