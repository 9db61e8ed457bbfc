//! The node's iceoryx2 ports in its domain, and answering an observation on them.

use egodrive_ipc::{CommandV1, Domain, Ipc, NoiseV1, ObservationV1, PolicyHeaderV1, Role, Services, Wake};
use egodrive_runtime::Mode;
use egodrive_shared::Command;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;

use crate::options::{NodeError, iox};
use crate::stepper::Stepper;

/// The node's ports in its domain.
pub struct NodePorts {
    /// The services (keeps the iceoryx2 node alive).
    pub services: Services,
    pub(crate) observations: Subscriber<Ipc, ObservationV1, ()>,
    pub(crate) noise: Subscriber<Ipc, NoiseV1, ()>,
    pub(crate) policy: Subscriber<Ipc, [u8], PolicyHeaderV1>,
    pub(crate) commands: Publisher<Ipc, CommandV1, ()>,
    pub(crate) wake_sim: Notifier<Ipc>,
    pub(crate) wake_trainer: Notifier<Ipc>,
    pub(crate) listener: Listener<Ipc>,
}

impl NodePorts {
    /// Opens the node's ports in `domain` (cleaning dead peers first).
    pub fn open(domain: &Domain) -> Result<Self, NodeError> {
        let services = Services::open(domain, Role::Node)?;
        Ok(Self {
            observations: services.observations.subscriber_builder().create().map_err(iox("observation subscriber"))?,
            noise: services.noise.subscriber_builder().create().map_err(iox("noise subscriber"))?,
            policy: services.policy.subscriber_builder().create().map_err(iox("policy subscriber"))?,
            commands: services.commands.publisher_builder().create().map_err(iox("command publisher"))?,
            wake_sim: services.wake(Wake::Sim).notifier_builder().create().map_err(iox("sim notifier"))?,
            wake_trainer: services.wake(Wake::Trainer).notifier_builder().create().map_err(iox("trainer notifier"))?,
            listener: services.wake(Wake::Node).listener_builder().create().map_err(iox("node listener"))?,
            services,
        })
    }
}

/// Steps `obs` into a loaned command sample, in place in shared memory, and sends it.
pub(crate) fn answer<S: Stepper>(
    commands: &Publisher<Ipc, CommandV1, ()>,
    stepper: &mut S,
    obs: &ObservationV1,
    mode: Mode,
    now_ns: u64,
    policy_seq: u64,
    flags: u32,
) -> Result<(), NodeError> {
    let sample = commands.loan_uninit().map_err(iox("command loan"))?;
    let mut sample = sample.write_payload(CommandV1 {
        frame: obs.frame,
        policy_seq,
        flags,
        reserved: 0,
        command: Command::default(),
    });
    stepper.step(&obs.observation, mode, now_ns, &mut sample.payload_mut().command);
    sample.send().map_err(iox("command send"))?;
    Ok(())
}
