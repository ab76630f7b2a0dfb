"""ament_python package gyro_loop: the node graph, the core math and the offline tools."""

from glob import glob

from setuptools import setup

package_name = "gyro_loop"

setup(
    name=package_name,
    version="0.1.0",
    packages=["gyro_sim", "gyro_sim.core", "gyro_sim.loop", "gyro_sim.ros", "gyro_sim.bag", "gyro_sim.montecarlo",
              "gyro_sim.tools", "gyro_controller", "gyro_estimator"],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml", "docs/datasheet.json"]),
        ("share/" + package_name + "/config", sorted(glob("config/*.yaml") + glob("config/*.xml"))),
        ("share/" + package_name + "/config/scenarios", sorted(glob("config/scenarios/*.yaml"))),
        ("share/" + package_name + "/config/montecarlo", sorted(glob("config/montecarlo/*.yaml"))),
        ("share/" + package_name + "/config/gyros", sorted(glob("config/gyros/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="gyro_loop developers",
    maintainer_email="gyro-loop@example.com",
    description="Adaptive backstepping control of a MEMS gyroscope as a ROS 2 Jazzy node graph.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "plant_node = gyro_sim.tools.entry:plant_node",
            "controller_node = gyro_sim.tools.entry:controller_node",
            "estimator_node = gyro_sim.tools.entry:estimator_node",
            "recorder_node = gyro_sim.tools.entry:recorder_node",
            "player_node = gyro_sim.tools.entry:player_node",
            "gyro_run = gyro_sim.tools.entry:gyro_run",
            "gyro_analyze = gyro_sim.tools.entry:gyro_analyze",
            "gyro_reproduce = gyro_sim.tools.entry:gyro_reproduce",
            "gyro_replay = gyro_sim.tools.entry:gyro_replay",
            "gyro_montecarlo = gyro_sim.tools.entry:gyro_montecarlo",
            "gyro_characterize = gyro_sim.tools.entry:gyro_characterize",
            "gyro_simulate = gyro_sim.tools.entry:gyro_simulate",
            "gyro_node = gyro_sim.tools.entry:gyro_node",
        ],
    },
)
