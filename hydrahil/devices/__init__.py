"""Emulated devices that speak their own protocol: CANopen CiA 408 valve, CiA 406 encoder,
CiA 402 drive, and hydrahil's CANopen master that drives them."""
