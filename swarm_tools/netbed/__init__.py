"""A multi-host test bed on one machine: network namespaces, a bridge, impaired links."""
