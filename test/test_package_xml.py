"""package.xml is valid format 3, declares every dependency the code imports, and every key resolves.

"Resolves" is checked against test/data/rosdep_keys.yaml: the rosdep rules for Kilted on
Ubuntu 24.04, read from a stated ros/rosdistro commit (see the file's header).
"""
import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
ROSDEP_KEYS = yaml.safe_load((REPO / 'test' / 'data' / 'rosdep_keys.yaml').read_text())
DEPENDENCY_TAGS = ('depend', 'build_depend', 'buildtool_depend', 'build_export_depend', 'exec_depend',
                   'test_depend', 'doc_depend')
PIP_ONLY = None   # imported, but no rosdep key exists: pip only (package.xml says so in a comment)

# import name -> package.xml key (rosdep key or ROS package name), or PIP_ONLY
IMPORT_TO_DEPENDENCY = {
    'rclpy': 'rclpy',
    'std_msgs': 'std_msgs',
    'sensor_msgs': 'sensor_msgs',
    'geometry_msgs': 'geometry_msgs',
    'visualization_msgs': 'visualization_msgs',
    'trajectory_msgs': 'trajectory_msgs',
    'lifecycle_msgs': 'lifecycle_msgs',
    'builtin_interfaces': 'builtin_interfaces',
    'rcl_interfaces': 'rcl_interfaces',
    'rosgraph_msgs': 'rosgraph_msgs',
    'ament_index_python': 'ament_index_python',
    'launch': 'launch',
    'launch_ros': 'launch_ros',
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'tqdm': 'python3-tqdm',
    'matplotlib': 'python3-matplotlib',
    'mpl_toolkits': 'python3-matplotlib',        # ships inside matplotlib (mplot3d)
    'PIL': 'python3-pil',
    'torch': 'python3-torch',
    'safetensors': PIP_ONLY,
    'rosbags': 'python3-rosbags-pip',
    'pybullet': 'python3-pybullet-pip',
    'pybullet_data': 'python3-pybullet-pip',
    'bvhio': PIP_ONLY,
    'setuptools': 'python3-setuptools',
    'tensorboard': 'python3-tensorboard-pip',
}
# modules that import another distribution's package (torch.utils.tensorboard needs tensorboard)
PULLS_IN = {'torch.utils.tensorboard': 'tensorboard'}


def _manifest():
    root = ET.parse(REPO / 'package.xml').getroot()
    return root


def _requirement_names():
    names = set()
    for line in (REPO / 'requirements.txt').read_text().splitlines():
        line = line.split('#')[0].strip()
        if line:
            names.add(re.split(r'[=<>!~\[ ]', line)[0].lower())
    return names


def _declared(root, *tags):
    names = set()
    for tag in tags:
        names |= {element.text.strip() for element in root.iter(tag)}
    return names


def _third_party_imports(folder):
    stdlib = set(sys.stdlib_module_names)
    found = {}
    for path in sorted(folder.rglob('*.py')):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in stdlib and top != 'motion_synth_node':
                    found.setdefault(top, path.relative_to(REPO))
                for module, package in PULLS_IN.items():
                    if name == module or name.startswith(module + '.'):
                        found.setdefault(package, path.relative_to(REPO))
    return found


def test_manifest_is_format_3_and_names_the_package():
    root = _manifest()
    assert root.tag == 'package'
    assert root.get('format') == '3'
    assert root.findtext('name') == 'motion_synth_node'
    assert root.findtext('export/build_type') == 'ament_python'
    for tag in ('version', 'description', 'maintainer', 'license'):
        assert (root.findtext(tag) or '').strip(), f'package.xml lacks <{tag}>'


def test_every_runtime_import_is_declared():
    declared = _declared(_manifest(), 'exec_depend', 'depend')
    imports = _third_party_imports(REPO / 'motion_synth_node')
    imports.update(_third_party_imports(REPO / 'launch'))
    missing = []
    for module, where in sorted(imports.items()):
        assert module in IMPORT_TO_DEPENDENCY, f'{where} imports {module}: add it to IMPORT_TO_DEPENDENCY'
        if IMPORT_TO_DEPENDENCY[module] is PIP_ONLY:
            assert module in ROSDEP_KEYS['pip_only'], f'{module}: say why it is pip-only in rosdep_keys.yaml'
            assert module.lower() in _requirement_names(), f'{module} (pip-only) is not in requirements.txt'
        elif IMPORT_TO_DEPENDENCY[module] not in declared:
            missing.append(f'{IMPORT_TO_DEPENDENCY[module]} (imported as {module} in {where})')
    assert not missing, 'package.xml lacks exec_depend: ' + ', '.join(missing)


# exec_depends that no module imports by name, and why each is needed all the same
USED_INDIRECTLY = {
    'lifecycle_msgs': 'the lifecycle services of the node (rclpy.lifecycle)',
    'python3-pil': 'GIFs (matplotlib PillowWriter)',
}


def test_every_exec_depend_is_used():
    imports = _third_party_imports(REPO / 'motion_synth_node')
    imports.update(_third_party_imports(REPO / 'launch'))
    used = {IMPORT_TO_DEPENDENCY.get(module) for module in imports} | set(USED_INDIRECTLY)
    unused = sorted(_declared(_manifest(), 'exec_depend', 'depend') - used)
    assert not unused, f'package.xml declares exec_depends nothing uses: {unused}'


def test_every_test_import_is_declared():
    root = _manifest()
    declared = _declared(root, 'exec_depend', 'test_depend', 'depend')
    test_only = {'pytest': 'python3-pytest', 'launch_testing': 'launch_testing',
                 'launch_testing_ros': 'launch_testing_ros',
                 'colcon_core': 'python3-colcon-common-extensions',
                 'colcon_python_setup_py': 'python3-colcon-common-extensions'}
    for module, where in sorted(_third_party_imports(REPO / 'test').items()):
        key = test_only.get(module) or IMPORT_TO_DEPENDENCY.get(module)
        assert key or module in IMPORT_TO_DEPENDENCY, f'{where} imports {module}: map it to a package.xml key'
        assert key is PIP_ONLY or key in declared, f'package.xml lacks a dependency on {key} ({where})'


def test_every_key_resolves_in_rosdep_for_kilted_on_noble():
    source = ROSDEP_KEYS['source']
    assert source['repository'] == 'ros/rosdistro'
    assert (source['os'], source['rosdistro']) == ('ubuntu:noble', 'kilted')
    assert re.fullmatch(r'[0-9a-f]{40}', source['commit']) and source['commit_date']
    keys = _declared(_manifest(), *DEPENDENCY_TAGS)
    unknown = sorted(keys - set(ROSDEP_KEYS['rules']))
    assert not unknown, f'package.xml keys with no known rosdep rule (test/data/rosdep_keys.yaml): {unknown}'
    for key in keys:
        rule = ROSDEP_KEYS['rules'][key]
        installers = set(rule) - {'from'}
        assert installers in ({'apt'}, {'pip'}) and rule[installers.pop()], f'{key}: {rule}'
        assert key.endswith('-pip') == ('pip' in rule), f'{key}: only -pip keys install with pip'


def test_pip_only_dependencies_are_not_rosdep_keys():
    declared = _declared(_manifest(), *DEPENDENCY_TAGS)
    for module in ROSDEP_KEYS['pip_only']:
        assert not any(module in key for key in declared), f'{module} is pip-only: no package.xml key for it'
        assert IMPORT_TO_DEPENDENCY[module] is PIP_ONLY
