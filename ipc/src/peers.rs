//! Who is alive in a domain, and the removal of dead processes' stale resources.
//!
//! A process killed with SIGKILL leaves its iceoryx2 node behind: its ports still hold slots
//! in the services and its shared memory stays mapped by name. Every side calls
//! [`cleanup_dead`] when it starts (and the simulator and node on their liveness checks), so
//! a killed process never blocks the next start (iceoryx2's node API: `Node::list`, then
//! `DeadNodeView::try_remove_stale_resources`).

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;

use crate::{Ipc, Role};

/// Removes the stale resources of every dead node of the domain `config`; returns how many
/// dead nodes were cleaned.
pub fn cleanup_dead(config: &Config) -> usize {
    let mut cleaned = 0;
    let listed = Node::<Ipc>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            let name = view.details().as_ref().map(|d| d.name().to_string()).unwrap_or_default();
            match view.try_remove_stale_resources() {
                Ok(()) => {
                    log::info!("removed the stale resources of dead node {name}");
                    cleaned += 1;
                }
                Err(e) => log::warn!("could not clean dead node {name}: {e:?}"),
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        log::warn!("listing the nodes of the domain: {e:?}");
    }
    cleaned
}

/// How many live nodes of `role` the domain `config` has; dead ones are cleaned on the way.
pub fn alive(config: &Config, role: Role) -> usize {
    let mut alive = 0;
    let mut dead = false;
    let _ = Node::<Ipc>::list(config, |state| {
        match state {
            NodeState::Alive(view)
                if view.details().as_ref().is_some_and(|d| d.name().as_str() == role.node_name()) =>
            {
                alive += 1
            }
            NodeState::Dead(_) => dead = true,
            _ => {}
        }
        CallbackProgression::Continue
    });
    if dead {
        cleanup_dead(config);
    }
    alive
}

/// Every node (alive, dead or otherwise) in the domain `config`: 0 after a clean shutdown
/// and a [`cleanup_dead`].
pub fn count_all(config: &Config) -> usize {
    let mut n = 0;
    let _ = Node::<Ipc>::list(config, |_| {
        n += 1;
        CallbackProgression::Continue
    });
    n
}
