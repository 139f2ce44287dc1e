"""An independent S3 client (boto3) for the upload tests: every object under a prefix with
its size, the SHA-256 of its downloaded bytes and its user metadata, as JSON on stdout.

usage: s3_objects.py ENDPOINT BUCKET PREFIX   (credentials from AWS_ACCESS_KEY_ID/SECRET)
"""
import hashlib
import json
import sys

import boto3
from botocore.config import Config

endpoint, bucket, prefix = sys.argv[1:4]
s3 = boto3.client(
    "s3",
    endpoint_url=endpoint,
    region_name="us-east-1",
    config=Config(s3={"addressing_style": "path"}, retries={"max_attempts": 2}),
)
out = []
for page in s3.get_paginator("list_objects_v2").paginate(Bucket=bucket, Prefix=prefix):
    for o in page.get("Contents", []):
        body = s3.get_object(Bucket=bucket, Key=o["Key"])
        data = body["Body"].read()
        out.append(
            {
                "key": o["Key"],
                "size": len(data),
                "sha256": hashlib.sha256(data).hexdigest(),
                "metadata": body.get("Metadata", {}),
            }
        )
uploads = s3.list_multipart_uploads(Bucket=bucket).get("Uploads", [])
print(json.dumps({"objects": out, "open_multipart_uploads": len(uploads)}))
