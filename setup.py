# Copyright 2026 dialoc_ros developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Build script of the dialoc_ros ament_python package."""

from setuptools import find_packages, setup

PACKAGE = 'dialoc_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*']),
    # The bundled DiaLoc-e checkpoint (scripts/rebuild_checkpoint.sh makes it again).
    package_data={PACKAGE: ['checkpoints/*.pt', 'data/handwritten/*', 'data/handwritten/seed70/*',
                            'data/phrasebanks/*.json',
                            'ros/fastdds_profile.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config',
         ['config/localizer.yaml', 'config/fastdds_profile.xml', 'config/localizer.rviz',
          'config/localizer_foxglove.json']),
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
