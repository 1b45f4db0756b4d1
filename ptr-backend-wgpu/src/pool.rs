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
    classes: Mutex<HashMap<u64, Class>>,
}

/// One size class: its free buffers and how many were ever created.
#[derive(Default)]
struct Class {
    free: Vec<wgpu::Buffer>,
    created: u64,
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

/// Power-of-two class of `bytes`; past the binding limit (where a rounded-up buffer could not be
/// bound) the exact size in 256-byte steps.
fn size_class(bytes: u64, binding_limit: u64) -> u64 {
    let class = bytes.max(MIN_BYTES).next_power_of_two();
    if class > binding_limit {
        bytes.max(MIN_BYTES).next_multiple_of(MIN_BYTES)
    } else {
        class
    }
}

impl BufferPool {
    pub(crate) fn take(&self, ctx: &Arc<Ctx>, bytes: u64) -> PooledBuffer {
        let class = size_class(bytes, ctx.binding_limit);
        let reused = {
            let mut classes = self.classes.lock().expect("buffer pool poisoned");
            let entry = classes.entry(class).or_default();
            let b = entry.free.pop();
            if b.is_none() {
                entry.created += 1;
            }
            b
        };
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
        let mut classes = self.classes.lock().expect("buffer pool poisoned");
        let entry = classes.entry(class).or_default();
        if entry.free.len() < MAX_FREE_PER_CLASS {
            entry.free.push(buffer);
        }
    }

    /// Number of free buffers and their total bytes (diagnostics and tests).
    pub(crate) fn stats(&self) -> (usize, u64) {
        let classes = self.classes.lock().expect("buffer pool poisoned");
        classes.iter().fold((0, 0), |(n, b), (c, e)| {
            (n + e.free.len(), b + c * e.free.len() as u64)
        })
    }

    /// Buffers ever created in the size class that holds `bytes`.
    pub(crate) fn created(&self, bytes: u64, binding_limit: u64) -> u64 {
        let classes = self.classes.lock().expect("buffer pool poisoned");
        classes
            .get(&size_class(bytes, binding_limit))
            .map_or(0, |e| e.created)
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
