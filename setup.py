"""Build script of the dialoc_ros ament_python package."""

from setuptools import find_packages, setup

PACKAGE = 'dialoc_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*']),
    # The bundled DiaLoc-e checkpoint (scripts/rebuild_checkpoint.sh makes it again).
    package_data={PACKAGE: ['checkpoints/*.pt']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', ['config/localizer.yaml']),
        (f'share/{PACKAGE}/launch', ['launch/localizer.launch.py']),
    ],
    install_requires=['setuptools'],
    python_requires='>=3.10',
    zip_safe=False,
    maintainer='dialoc_ros developers',
    maintainer_email='dialoc-ros@example.com',
    description='Dialog-based localization (DiaLoc) for ROS 2, with the WAY tools.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'dialoc = dialoc_ros.cli:main',
            'localizer = dialoc_ros.ros.localizer_node:main',
        ],
    },
)
