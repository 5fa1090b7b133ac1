site_name: wipservo
site_description: Vision-based velocity and pose control of a wheeled inverted pendulum
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default

nav:
  - Home: index.md
  - Tutorials:
      - Balancing the robot: tutorials/balance.md
      - The annulus task: tutorials/annulus.md
  - The model (equations.md): equations.md
  - Design: design.md
  - The engine: engine.md
  - Wheel contact (lift and slip): contact.md
  - ROS 2 and MCAP: ros2.md
  - The robot and the servo node: robot.md
  - Parameter reference: parameters.md
  - API reference:
      - wipservo.params: api/params.md
      - wipservo.dynamics: api/dynamics.md
      - wipservo.vision: api/vision.md
      - wipservo.control: api/control.md
      - wipservo.sim: api/sim.md
      - wipservo.experiments: api/experiments.md
      - wipservo.envs: api/envs.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - markdown-exec
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            show_submodules: false
            merge_init_into_class: true
