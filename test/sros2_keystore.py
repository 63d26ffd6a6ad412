"""
A ROS 2 security keystore made with openssl alone (the PyPI wheels have no ``sros2``).

The layout is the one ``ros2 security create_keystore`` / ``create_enclave`` write:
``public/`` and ``private/`` CA files, ``enclaves/governance.p7s`` and, per enclave,
``cert.pem``, ``key.pem``, both CA certificates, ``governance.p7s`` and
``permissions.p7s``. One self-signed EC CA is the identity and the permissions CA.
Each enclave's permissions allow it every topic and service under its own namespace,
``/clock``, ``/rosout``, ``/parameter_events`` and ``/diagnostics``.
"""

import pathlib
import shutil
import subprocess
from typing import Iterable

DOMAIN_MAX = 232

GOVERNANCE = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>{domain_max}</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"""

PERMISSIONS = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{enclave}">
      <subject_name>CN={enclave}</subject_name>
      <validity><not_before>2020-01-01T00:00:00</not_before>
        <not_after>2040-01-01T00:00:00</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>{domain_max}</max></id_range></domains>
        <publish><topics>{topics}</topics></publish>
        <subscribe><topics>{topics}</topics></subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"""


def _openssl(*args: str) -> None:
    subprocess.run(['openssl', *args], check=True, capture_output=True)


def _topics(namespace: str) -> str:
    """Topic expressions for an enclave: its namespace (topics, services) and shared ones."""
    ns = namespace.rstrip('/')
    names = [f'{prefix}{ns}/*' for prefix in ('rt', 'rq', 'rr')]
    names += ['rt/clock', 'rt/rosout', 'rt/parameter_events', 'rt/diagnostics',
              'ros_discovery_info']
    return ''.join(f'<topic>{n}</topic>' for n in names)


def make_keystore(root: pathlib.Path, enclaves: Iterable[str]) -> pathlib.Path:
    """
    Write a keystore at ``root`` with one enclave per name (e.g. ``/ns/node``).

    :return: the keystore path (``ROS_SECURITY_KEYSTORE``).
    :raises FileNotFoundError: without an ``openssl`` executable.
    :raises subprocess.CalledProcessError: if openssl fails.
    """
    if shutil.which('openssl') is None:
        raise FileNotFoundError('openssl')
    public, private, encl = root / 'public', root / 'private', root / 'enclaves'
    for d in (public, private, encl):
        d.mkdir(parents=True, exist_ok=True)
    ca_key, ca_cert = private / 'ca.key.pem', public / 'ca.cert.pem'
    _openssl('ecparam', '-name', 'prime256v1', '-genkey', '-noout', '-out', str(ca_key))
    _openssl('req', '-new', '-x509', '-key', str(ca_key), '-out', str(ca_cert), '-days',
             '3650', '-subj', '/CN=sros2testCA', '-sha256')
    for name in ('identity_ca', 'permissions_ca'):
        shutil.copy(ca_cert, public / f'{name}.cert.pem')
        shutil.copy(ca_key, private / f'{name}.key.pem')
    gov_xml = encl / 'governance.xml'
    gov_xml.write_text(GOVERNANCE.format(domain_max=DOMAIN_MAX))
    _sign(gov_xml, encl / 'governance.p7s', ca_cert, ca_key)
    for enclave in enclaves:
        d = encl / enclave.strip('/')
        d.mkdir(parents=True, exist_ok=True)
        key, csr, cert = d / 'key.pem', d / 'req.csr', d / 'cert.pem'
        _openssl('ecparam', '-name', 'prime256v1', '-genkey', '-noout', '-out', str(key))
        subject = '/CN=' + enclave.replace('/', '\\/')    # openssl: '\/' in a value
        _openssl('req', '-new', '-key', str(key), '-out', str(csr), '-subj', subject)
        _openssl('x509', '-req', '-in', str(csr), '-CA', str(ca_cert), '-CAkey', str(ca_key),
                 '-CAcreateserial', '-out', str(cert), '-days', '3650', '-sha256')
        for name in ('identity_ca', 'permissions_ca'):
            shutil.copy(ca_cert, d / f'{name}.cert.pem')
        shutil.copy(encl / 'governance.p7s', d / 'governance.p7s')
        namespace = enclave.rsplit('/', 1)[0] or '/'
        perms = d / 'permissions.xml'
        perms.write_text(PERMISSIONS.format(enclave=enclave, domain_max=DOMAIN_MAX,
                                            topics=_topics(namespace)))
        _sign(perms, d / 'permissions.p7s', ca_cert, ca_key)
    return root


def _sign(xml: pathlib.Path, out: pathlib.Path, cert: pathlib.Path,
          key: pathlib.Path) -> None:
    _openssl('smime', '-sign', '-text', '-in', str(xml), '-out', str(out), '-signer', str(cert),
             '-inkey', str(key))
