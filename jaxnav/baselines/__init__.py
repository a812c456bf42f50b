"""The paper's comparison methods (Table 1-2): A*-APF and RRT-DWA.

Importing this package registers their pipelines with :func:`jaxnav.sim.register_pipeline`;
``jaxnav.sim.get_pipeline`` imports it on first use of one of their names.
"""
