"""package.xml is valid format 3 and declares every dependency the code imports."""
import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# import name -> package.xml key (rosdep key or ROS package name)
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
    'safetensors': 'python3-safetensors',
    'rosbags': 'python3-rosbags-pip',
    'pybullet': 'python3-pybullet-pip',
    'pybullet_data': 'python3-pybullet-pip',
    'bvhio': 'python3-bvhio-pip',
    'setuptools': 'python3-setuptools',
    'tensorboard': 'python3-tensorboard-pip',
}
# modules that import another distribution's package (torch.utils.tensorboard needs tensorboard)
PULLS_IN = {'torch.utils.tensorboard': 'tensorboard'}


def _manifest():
    root = ET.parse(REPO / 'package.xml').getroot()
    return root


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
        if IMPORT_TO_DEPENDENCY[module] not in declared:
            missing.append(f'{IMPORT_TO_DEPENDENCY[module]} (imported as {module} in {where})')
    assert not missing, 'package.xml lacks exec_depend: ' + ', '.join(missing)


def test_every_test_import_is_declared():
    root = _manifest()
    declared = _declared(root, 'exec_depend', 'test_depend', 'depend')
    test_only = {'pytest': 'python3-pytest', 'launch_testing': 'launch_testing',
                 'launch_testing_ros': 'launch_testing_ros'}
    for module, where in sorted(_third_party_imports(REPO / 'test').items()):
        key = test_only.get(module) or IMPORT_TO_DEPENDENCY.get(module)
        assert key, f'{where} imports {module}: map it to a package.xml key'
        assert key in declared, f'package.xml lacks a dependency on {key} ({where})'
