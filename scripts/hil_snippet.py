"""Connect to an egodrive domain from Python (iceoryx2 0.10 PyPI bindings): the README's snippet.

`scripts/hil_client.py` connects with exactly this function, and `tests/tests/hil.rs` runs that
client, so the snippet is tested. `ObservationV1` and `CommandV1` are ctypes mirrors of
`ipc/src/payload.rs` (see `hil_client.py`).
"""

import iceoryx2 as iox2


def connect(domain, node_name, ObservationV1, CommandV1):
    config = iox2.config.default()
    # The domain (`--domain` of egodrive-sim serve and egodrive-node) is the prefix egd_<domain>_.
    config.global_cfg.prefix = iox2.FileName.new(f"egd_{domain}_")
    # Any node name: a process answers observations by its ports, not by its name.
    node = iox2.NodeBuilder.new().name(iox2.NodeName.new(node_name)).config(config).create(iox2.ServiceType.Ipc)

    def open_service(name, payload, history):
        # The settings every egodrive process uses (ipc/src/lib.rs `Services`); others fail to open.
        return (
            node.service_builder(iox2.ServiceName.new(name))
            .publish_subscribe(payload)
            .history_size(history)
            .subscriber_max_buffer_size(128)
            .subscriber_max_borrowed_samples(4)
            .enable_safe_overflow(True)
            .max_publishers(4)
            .max_subscribers(8)
            .max_nodes(16)
            .open_or_create()
        )

    observations = open_service("egodrive/observation", ObservationV1, 32).subscriber_builder().create()
    commands = open_service("egodrive/command", CommandV1, 0).publisher_builder().create()
    return node, observations, commands
