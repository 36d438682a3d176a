# Free motion: Table 3.1, no external object (Fig. 3.3a).
plant:
  ros__parameters:
    use_contact: false
