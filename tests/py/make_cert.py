#!/usr/bin/env python3
"""A self-signed certificate and its key, valid from NOT_BEFORE_DAYS to NOT_AFTER_DAYS
relative to now (negative: in the past), made with the `cryptography` package (an
independent X.509 writer; openssl 3.0's `req` takes no dates in the past).

Usage: make_cert.py CERT KEY NOT_BEFORE_DAYS NOT_AFTER_DAYS [rsa|ec] [CA_CERT CA_KEY]
With CA_CERT and CA_KEY (PEM) the certificate is a client certificate signed by that CA
(extended key usage clientAuth) instead of a self-signed one.
"""
import datetime
import sys

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec, rsa
from cryptography.x509.oid import NameOID

cert_path, key_path, nb, na = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
kind = sys.argv[5] if len(sys.argv) > 5 else "rsa"
key = rsa.generate_private_key(65537, 2048) if kind == "rsa" else ec.generate_private_key(ec.SECP256R1())
name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "127.0.0.1")])
now = datetime.datetime.now(datetime.timezone.utc)
builder = (
    x509.CertificateBuilder()
    .subject_name(name)
    .public_key(key.public_key())
    .serial_number(x509.random_serial_number())
    .not_valid_before(now + datetime.timedelta(days=nb))
    .not_valid_after(now + datetime.timedelta(days=na))
)
if len(sys.argv) > 7:
    from cryptography.x509.oid import ExtendedKeyUsageOID

    with open(sys.argv[6], "rb") as f:
        ca = x509.load_pem_x509_certificate(f.read())
    with open(sys.argv[7], "rb") as f:
        ca_key = serialization.load_pem_private_key(f.read(), password=None)
    cert = (
        builder.issuer_name(ca.subject)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
else:
    cert = (
        builder.issuer_name(name)
        .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost")]), critical=False)
        .sign(key, hashes.SHA256())
    )
with open(cert_path, "wb") as f:
    f.write(cert.public_bytes(serialization.Encoding.PEM))
with open(key_path, "wb") as f:
    f.write(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                              serialization.NoEncryption()))
