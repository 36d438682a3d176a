# A box the ellipse's left end runs into: x in [-0.45, -0.22] m, y in [0.35, 0.65] m.
plant:
  ros__parameters:
    use_contact: true
contact_emulator:
  ros__parameters:
    shape: box
    center: [-0.335, 0.5]
    half_extents: [0.115, 0.15]
