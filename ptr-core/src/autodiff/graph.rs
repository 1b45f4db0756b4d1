//! The autodiff graph: nodes created by tracked ops, the backward walk, gradients, `no_grad`
//! scopes and diagnostics (live-node count, which rules ran).
//!
//! Nodes are reference counted and owned only by the tensors (and downstream nodes) that use them,
//! so a forward pass whose outputs are dropped frees its whole graph. The backward walk takes each
//! node's rule (and the tensors it saved) out as it runs it and drops each intermediate gradient as
//! soon as it has been propagated, so memory shrinks as the walk proceeds; a graph is therefore
//! walked once (run the forward again for a second backward).

use crate::backend::Backend;
use std::cell::{Cell, RefCell};
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// Identifier of a graph node (stable for a parameter's leaf while the tensor lives).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub u64);

static NEXT_ID: AtomicU64 = AtomicU64::new(1);
static LIVE_NODES: AtomicUsize = AtomicUsize::new(0);

impl NodeId {
    fn fresh() -> Self {
        NodeId(NEXT_ID.fetch_add(1, Ordering::Relaxed))
    }
}

/// A backward rule: upstream gradient and which parents need one -> one gradient per parent.
pub(crate) type BackwardFn<B> = Box<
    dyn FnOnce(<B as Backend>::FloatPrim, &[bool]) -> Vec<Option<<B as Backend>::FloatPrim>> + Send,
>;

pub(crate) type NodeRef<B> = Arc<Node<B>>;

/// One node: a leaf that requires grad, or the output of a tracked op.
pub struct Node<B: Backend> {
    pub(crate) id: NodeId,
    pub(crate) op: &'static str,
    pub(crate) parents: Vec<Option<NodeRef<B>>>,
    pub(crate) rule: Mutex<Option<BackwardFn<B>>>,
}

impl<B: Backend> Node<B> {
    pub(crate) fn leaf() -> NodeRef<B> {
        LIVE_NODES.fetch_add(1, Ordering::Relaxed);
        Arc::new(Node {
            id: NodeId::fresh(),
            op: "leaf",
            parents: Vec::new(),
            rule: Mutex::new(None),
        })
    }

    pub(crate) fn op(
        op: &'static str,
        parents: Vec<Option<NodeRef<B>>>,
        rule: BackwardFn<B>,
    ) -> NodeRef<B> {
        LIVE_NODES.fetch_add(1, Ordering::Relaxed);
        Arc::new(Node {
            id: NodeId::fresh(),
            op,
            parents,
            rule: Mutex::new(Some(rule)),
        })
    }

    pub(crate) fn is_leaf(&self) -> bool {
        self.op == "leaf"
    }
}

impl<B: Backend> Drop for Node<B> {
    fn drop(&mut self) {
        LIVE_NODES.fetch_sub(1, Ordering::Relaxed);
        // Unlink iteratively: a long chain dropped recursively would overflow the stack.
        let mut stack: Vec<NodeRef<B>> = self.parents.drain(..).flatten().collect();
        while let Some(n) = stack.pop() {
            if let Ok(mut node) = Arc::try_unwrap(n) {
                stack.extend(node.parents.drain(..).flatten());
            }
        }
    }
}

/// Number of graph nodes alive in the process (all threads). For leak diagnostics; tests that
/// run in parallel should prefer a `Weak` to a specific node.
pub fn live_nodes() -> usize {
    LIVE_NODES.load(Ordering::Relaxed)
}

thread_local! {
    static NO_GRAD_DEPTH: Cell<usize> = const { Cell::new(0) };
    static EXECUTED: RefCell<Option<HashSet<&'static str>>> = const { RefCell::new(None) };
}

/// Runs `f` with graph recording off on this thread: ops on tracked tensors give untracked results.
pub fn no_grad<R>(f: impl FnOnce() -> R) -> R {
    struct Guard;
    impl Drop for Guard {
        fn drop(&mut self) {
            NO_GRAD_DEPTH.with(|d| d.set(d.get() - 1));
        }
    }
    NO_GRAD_DEPTH.with(|d| d.set(d.get() + 1));
    let _g = Guard;
    f()
}

/// Whether ops record graph nodes on this thread (false inside `no_grad`).
pub fn grad_enabled() -> bool {
    NO_GRAD_DEPTH.with(|d| d.get() == 0)
}

/// Runs `f` and returns the names of the backward rules executed on this thread meanwhile (for the
/// gradcheck coverage test).
pub fn record_executed_rules<R>(f: impl FnOnce() -> R) -> (R, HashSet<&'static str>) {
    let prev = EXECUTED.with(|e| e.borrow_mut().replace(HashSet::new()));
    let r = f();
    let got = EXECUTED.with(|e| e.borrow_mut().take()).unwrap_or_default();
    // Nested recorders: the outer one also sees what the inner one saw.
    let restored = prev.map(|p| p.union(&got).copied().collect());
    EXECUTED.with(|e| *e.borrow_mut() = restored);
    (r, got)
}

fn note_executed(op: &'static str) {
    EXECUTED.with(|e| {
        if let Some(s) = e.borrow_mut().as_mut() {
            s.insert(op);
        }
    });
}

/// Gradients of the leaves (tensors marked with `require_grad`) from one backward pass, as inner
/// backend tensors keyed by node id.
pub struct Gradients<B: Backend> {
    pub(crate) map: HashMap<NodeId, B::FloatPrim>,
}

impl<B: Backend> Gradients<B> {
    /// An empty set (for accumulating by hand).
    pub fn new() -> Self {
        Gradients {
            map: HashMap::new(),
        }
    }
    pub fn get_by_id(&self, id: NodeId) -> Option<&B::FloatPrim> {
        self.map.get(&id)
    }
    pub fn remove_by_id(&mut self, id: NodeId) -> Option<B::FloatPrim> {
        self.map.remove(&id)
    }
    pub fn insert_by_id(&mut self, id: NodeId, grad: B::FloatPrim) {
        self.map.insert(id, grad);
    }
    pub fn ids(&self) -> Vec<NodeId> {
        let mut v: Vec<NodeId> = self.map.keys().copied().collect();
        v.sort();
        v
    }
    pub fn len(&self) -> usize {
        self.map.len()
    }
    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }
}

impl<B: Backend> Default for Gradients<B> {
    fn default() -> Self {
        Self::new()
    }
}

/// Nodes reachable from `root`, parents before children.
fn topo_order<B: Backend>(root: &NodeRef<B>) -> Vec<NodeRef<B>> {
    let mut order = Vec::new();
    let mut seen: HashSet<NodeId> = HashSet::new();
    // (node, next parent to visit)
    let mut stack: Vec<(NodeRef<B>, usize)> = vec![(root.clone(), 0)];
    seen.insert(root.id);
    while let Some((node, i)) = stack.pop() {
        if i < node.parents.len() {
            let next = node.parents[i].clone();
            stack.push((node, i + 1));
            if let Some(p) = next {
                if seen.insert(p.id) {
                    stack.push((p, 0));
                }
            }
        } else {
            order.push(node);
        }
    }
    order
}

/// Backpropagates `seed` (the gradient of the root output) from `root`.
pub(crate) fn run_backward<B: Backend>(root: &NodeRef<B>, seed: B::FloatPrim) -> Gradients<B> {
    let order = topo_order(root);
    let mut grads: HashMap<NodeId, B::FloatPrim> = HashMap::new();
    grads.insert(root.id, seed);
    let mut out = Gradients::new();
    for node in order.into_iter().rev() {
        let Some(g) = grads.remove(&node.id) else {
            continue;
        };
        if node.is_leaf() {
            out.map.insert(node.id, g);
            continue;
        }
        let rule = node
            .rule
            .lock()
            .expect("autodiff node lock poisoned")
            .take()
            .unwrap_or_else(|| panic!("backward: the graph through op `{}` was already walked; run the forward again for a second backward", node.op));
        let needs: Vec<bool> = node.parents.iter().map(|p| p.is_some()).collect();
        let pgrads = rule(g, &needs);
        note_executed(node.op);
        debug_assert_eq!(
            pgrads.len(),
            node.parents.len(),
            "rule `{}` returned a wrong number of grads",
            node.op
        );
        for (p, pg) in node.parents.iter().zip(pgrads) {
            if let (Some(p), Some(pg)) = (p, pg) {
                match grads.remove(&p.id) {
                    Some(acc) => {
                        grads.insert(p.id, B::float_binary(acc, pg, crate::ops::BinaryOp::Add));
                    }
                    None => {
                        grads.insert(p.id, pg);
                    }
                }
            }
        }
    }
    out
}
