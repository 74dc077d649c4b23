# Reads a spinrig recording with the Python mcap packages only (pip install mcap mcap-protobuf-support).
import sys
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

with open(sys.argv[1] if len(sys.argv) > 1 else "recordings/hammer-collocated.mcap", "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    print({m.name: m.metadata for m in reader.iter_metadata()}["spinrig.session"])
    for schema, channel, message, block in reader.iter_decoded_messages(topics=["/daq/hammer", "/daq/accel"]):
        print(channel.topic, block.first_sample, len(block.samples), f"{max(block.samples):.1f} {block.unit}")
