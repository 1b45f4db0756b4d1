//! Buffer pool: storage buffers are handed out by power-of-two size class and go back to the pool
//! when the last tensor holding them drops, so steady-state training allocates no GPU memory.

use crate::context::Ctx;
use std::collections::HashMap;
use std::fmt;
use std::sync::{Arc, Mutex, Weak};

/// Smallest buffer handed out (bytes); also keeps zero-sized tensors bindable.
const MIN_BYTES: u64 = 256;
/// Free buffers kept per size class; more are released to the driver.
const MAX_FREE_PER_CLASS: usize = 64;

/// Free buffers by size class.
#[derive(Default)]
pub(crate) struct BufferPool {
    free: Mutex<HashMap<u64, Vec<wgpu::Buffer>>>,
}

/// A storage buffer that returns to the pool on drop.
pub struct PooledBuffer {
    buffer: Option<wgpu::Buffer>,
    class: u64,
    ctx: Weak<Ctx>,
}

impl fmt::Debug for PooledBuffer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "PooledBuffer({} bytes)", self.class)
    }
}

fn size_class(bytes: u64) -> u64 {
    bytes.max(MIN_BYTES).next_power_of_two()
}

impl BufferPool {
    pub(crate) fn take(&self, ctx: &Arc<Ctx>, bytes: u64) -> PooledBuffer {
        let class = size_class(bytes);
        let reused = self
            .free
            .lock()
            .expect("buffer pool poisoned")
            .get_mut(&class)
            .and_then(Vec::pop);
        let buffer = reused.unwrap_or_else(|| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("ptr-tensor"),
                size: class,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        });
        PooledBuffer {
            buffer: Some(buffer),
            class,
            ctx: Arc::downgrade(ctx),
        }
    }

    fn give_back(&self, class: u64, buffer: wgpu::Buffer) {
        let mut free = self.free.lock().expect("buffer pool poisoned");
        let list = free.entry(class).or_default();
        if list.len() < MAX_FREE_PER_CLASS {
            list.push(buffer);
        }
    }

    /// Number of free buffers and their total bytes (diagnostics and tests).
    pub(crate) fn stats(&self) -> (usize, u64) {
        let free = self.free.lock().expect("buffer pool poisoned");
        free.iter()
            .fold((0, 0), |(n, b), (c, l)| (n + l.len(), b + c * l.len() as u64))
    }
}

impl PooledBuffer {
    /// The wgpu buffer.
    pub(crate) fn raw(&self) -> &wgpu::Buffer {
        self.buffer
            .as_ref()
            .expect("PooledBuffer holds its buffer until drop")
    }
}

impl Drop for PooledBuffer {
    fn drop(&mut self) {
        if let (Some(ctx), Some(buffer)) = (self.ctx.upgrade(), self.buffer.take()) {
            ctx.pool.give_back(self.class, buffer);
        }
    }
}
