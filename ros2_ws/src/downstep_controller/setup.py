"""ament_python package downstep_controller; config/, models/ and data/ install to share/."""

from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'downstep_controller'


def share_files():
    """Install every file under config/, models/ and data/ into share/downstep_controller/."""
    entries = [
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ]
    for folder in ('config', 'models', 'data'):
        for path in sorted(glob(os.path.join(folder, '**', '*'), recursive=True)):
            if os.path.isfile(path):
                entries.append((os.path.join('share', PACKAGE, os.path.dirname(path)), [path]))
    return entries


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=share_files(),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Downstep Robotics',
    maintainer_email='engineering@downstep-robotics.dev',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='MIT',
    entry_points={
        'console_scripts': [
            'controller_node = downstep_controller.controller_node:main',
        ],
    },
)
