"""The system as a whole: the graph as data (nodes, namespaces, parameters), the supervisor that
starts and stops its processes, ``uav-wet up``, and the SROS2 policy of the graph."""
