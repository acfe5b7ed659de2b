"""ament_python package set-up for pea_stage.

install_requires names only plain Python packages (numpy, PyYAML, and rosbags, mcap,
matplotlib for recording and analysis, tqdm for progress displays, scipy and control,
python-control, for identification, margins and discretisation, numba, which compiles
the laws' and the stage's kernels: without it they run as plain Python, hundreds of
times slower); rclpy and the
message packages come from the ROS 2 installation (package.xml exec_depends) or, in
the project's virtual environment, from requirements.txt. setup.py never requires
the PyPI ROS wheels.
"""

from glob import glob

from setuptools import find_packages, setup

package_name = "pea_stage"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={package_name: ["data/*.csv", "data/*.json"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/config/stages", glob("config/stages/*.yaml")),
        ("share/" + package_name + "/config/controller", glob("config/controller/*.yaml")),
        ("share/" + package_name + "/config/tuned", glob("config/tuned/*.yaml")),
        ("share/" + package_name + "/config/families", glob("config/families/*.yaml")),
        ("share/" + package_name + "/config/families/designs",
         glob("config/families/designs/*.yaml")),
    ],
    install_requires=["setuptools", "numpy", "PyYAML", "rosbags", "mcap", "matplotlib",
                      "tqdm", "scipy", "control", "numba"],
    zip_safe=True,
    maintainer="pea_stage maintainers",
    maintainer_email="maintainers@pea-stage.org",
    description="NTSMC control of a piezoelectric nanopositioning stage (ROS 2).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "simulate = pea_stage.tools.simulate:main",
            "plant = pea_stage.nodes.plant:main",
            "controller = pea_stage.nodes.controller:main",
            "stage = pea_stage.nodes.stage:main",
            "trajectory = pea_stage.nodes.trajectory:main",
            "recorder = pea_stage.nodes.recorder:main",
            "replay = pea_stage.nodes.replay:main",
            "metrics = pea_stage.tools.metrics:main",
            "published_tables = pea_stage.tools.published_tables:main",
            "characterize = pea_stage.tools.characterize:main",
            "gcs_emulator = pea_stage.tools.gcs_emulator:main",
            "pi_gcs_check = pea_stage.tools.pi_gcs_check:main",
            "benchmark = pea_stage.tools.benchmark:main",
            "tune = pea_stage.tools.tune:main",
            "identify = pea_stage.tools.identify:main",
            "learn = pea_stage.tools.learn:main",
            "live = pea_stage.nodes.live:main",
        ],
        # stage backends of the plant, by name; a lab adds its own in its package
        "pea_stage.backends": [
            "sim = pea_stage.backends.sim:SimBackend",
            "pi_gcs = pea_stage.backends.pi_gcs:PiGcsBackend",
            "nidaqmx = pea_stage.backends.nidaqmx_backend:NidaqmxBackend",
        ],
    },
    extras_require={"pi_gcs": ["pipython"], "nidaqmx": ["nidaqmx"], "tune": ["optuna"],
                    "dask": ["dask[distributed]", "distributed"], "live": ["foxglove-sdk"]},
)
