"""boto3, the AWS SDK for Python, as tests/object_store.rs's independent S3 client: it puts the
recordings into the server and takes the datasets out, so what tgm wrote is read by another
tool.

    python3 s3_client.py ENDPOINT bucket NAME          create a bucket
    python3 s3_client.py ENDPOINT put DIR s3://B/P/    every file under DIR, as P/relative/path
    python3 s3_client.py ENDPOINT put-file FILE s3://B/KEY
    python3 s3_client.py ENDPOINT get s3://B/P/ DIR    every object under P/, into DIR
    python3 s3_client.py ENDPOINT ls s3://B/P/         every key under P/ and its size, sorted

Credentials are the test's AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY.
"""

import os
import sys

import boto3


def split(url):
    assert url.startswith("s3://"), url
    bucket, _, prefix = url[len("s3://") :].partition("/")
    return bucket, prefix


def keys(client, bucket, prefix):
    paginator = client.get_paginator("list_objects_v2")
    for page in paginator.paginate(Bucket=bucket, Prefix=prefix):
        for item in page.get("Contents", []):
            yield item["Key"], item["Size"]


def main():
    endpoint, command, *rest = sys.argv[1:]
    client = boto3.client(
        "s3",
        endpoint_url=endpoint,
        region_name=os.environ.get("AWS_REGION", "us-east-1"),
        aws_access_key_id=os.environ["AWS_ACCESS_KEY_ID"],
        aws_secret_access_key=os.environ["AWS_SECRET_ACCESS_KEY"],
    )
    if command == "bucket":
        client.create_bucket(Bucket=rest[0])
    elif command == "put":
        source, url = rest
        bucket, prefix = split(url)
        for root, _, files in os.walk(source):
            for name in sorted(files):
                path = os.path.join(root, name)
                key = prefix + os.path.relpath(path, source).replace(os.sep, "/")
                client.upload_file(path, bucket, key)
    elif command == "put-file":
        source, url = rest
        bucket, key = split(url)
        client.upload_file(source, bucket, key)
    elif command == "get":
        url, target = rest
        bucket, prefix = split(url)
        for key, _ in keys(client, bucket, prefix):
            path = os.path.join(target, key[len(prefix) :])
            os.makedirs(os.path.dirname(path), exist_ok=True)
            client.download_file(bucket, key, path)
    elif command == "ls":
        bucket, prefix = split(rest[0])
        for key, size in sorted(keys(client, bucket, prefix)):
            print(f"{key[len(prefix):]} {size}")
    else:
        sys.exit(f"unknown command {command}")


if __name__ == "__main__":
    main()
