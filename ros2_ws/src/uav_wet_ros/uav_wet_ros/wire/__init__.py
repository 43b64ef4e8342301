"""The wire: topic and node names and QoS, the slot-tagged array messages and their serialized
fast paths (CDR templates), the DDS profiles, subscriptions with the publisher's identity, trust by
origin and bounded decoding."""
