# Wall contact (Fig. 3.3b): face x = -0.2 m, the object on x < -0.2 m (outward normal +x).
plant:
  ros__parameters:
    use_contact: true
contact_emulator:
  ros__parameters:
    shape: half_plane
    point: [-0.2, 0.0]
    normal: [1.0, 0.0]
    stiffness: 10000.0
    damping: 30.0
    friction: 0.3
