# A disk of radius 0.1 m centred left of the ellipse's end; the tip slides round its rim.
plant:
  ros__parameters:
    use_contact: true
contact_emulator:
  ros__parameters:
    shape: disk
    center: [-0.32, 0.5]
    radius: 0.1
