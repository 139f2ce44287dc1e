"""The peer of `cargo bench --bench upload`: boto3's managed upload (`upload_file`, multipart
above 8 MiB, its default) of one file, with its wall and CPU time as JSON on stdout.

usage: s3_put.py ENDPOINT BUCKET KEY FILE   (credentials from AWS_ACCESS_KEY_ID/SECRET)
"""
import json
import resource
import sys
import time

import boto3
from botocore.config import Config

endpoint, bucket, key, path = sys.argv[1:5]
s3 = boto3.client(
    "s3",
    endpoint_url=endpoint,
    region_name="us-east-1",
    config=Config(s3={"addressing_style": "path"}, read_timeout=300),
)
r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
s3.upload_file(path, bucket, key)
head = s3.head_object(Bucket=bucket, Key=key)
wall = time.monotonic() - t0
r1 = resource.getrusage(resource.RUSAGE_SELF)
cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
print(json.dumps({"wall_s": wall, "cpu_s": cpu, "size": head["ContentLength"]}))
