//! Who is alive in a domain, and the removal of dead processes' stale resources.
//!
//! A process killed with SIGKILL leaves its iceoryx2 node behind: its ports still hold slots
//! in the services and its shared memory stays mapped by name. Every side calls
//! [`cleanup_dead`] when it starts (and the simulator and node on their liveness checks), so
//! a killed process never blocks the next start (iceoryx2's node API: `Node::list`, then
//! `DeadNodeView::try_remove_stale_resources`).

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::PortFactory;

use crate::{Ipc, Role, Services};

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

/// How many live nodes of `role` the domain `config` has, by their node name
/// ([`Role::node_name`]); dead ones are cleaned on the way. A process that does not use
/// egodrive's node names (a Python client) is not counted: see [`answering`] for who answers
/// observations.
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

/// How many live processes other than `services`' own answer observations in its domain
/// `config`: the live nodes holding a publisher on `egodrive/command`, whatever their node name
/// (`egodrive-node`, a trainer's node, a Python client). The node role is defined by that port,
/// not by a name (`payload`'s module docs). Dead nodes are cleaned on the way; their
/// publishers, left in the service until then, never count.
pub fn answering(config: &Config, services: &Services) -> usize {
    let own = *services.node.id();
    let mut alive = Vec::new();
    let mut dead = false;
    let _ = Node::<Ipc>::list(config, |state| {
        match state {
            NodeState::Alive(view) if *view.id() != own => alive.push(*view.id()),
            NodeState::Dead(_) => dead = true,
            _ => {}
        }
        CallbackProgression::Continue
    });
    if dead {
        cleanup_dead(config);
    }
    let mut answering = Vec::new();
    services.commands.dynamic_config().list_publishers(|p| {
        if alive.contains(&p.node_id) && !answering.contains(&p.node_id) {
            answering.push(p.node_id);
        }
        CallbackProgression::Continue
    });
    answering.len()
}
