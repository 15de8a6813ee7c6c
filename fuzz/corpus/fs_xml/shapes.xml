<?xml version="1.0"?>
<opencv_storage>
<K type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1754.1123627841946 0. 645.384741542759 0. 1752.9027557721547
    529.49022809895587 0. 0. 1.</data></K>
<dist type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    -0.071099999999999997 -0.185 0.00023000000000000001
    0.00055000000000000003 1.8400000000000001</data></dist>
<img_shape type_id="opencv-matrix">
  <rows>2</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    1024. 1280.</data></img_shape>
<rms>0.12345678901230001</rms>
<flags>14</flags>
<negative>-3</negative>
<when>"Fri Jan  3 10:00:00 2025"</when>
<rvecs type_id="opencv-matrix">
  <rows>3</rows>
  <cols>1</cols>
  <dt>"3d"</dt>
  <data>
    0.10000000000000001 -0.20000000000000001 0.29999999999999999 0.01
    0.02 -0.029999999999999999 1.5 -1.0000000000000001e-09
    2.0000000000000002e-05</data></rvecs>
<tvecs_f type_id="opencv-matrix">
  <rows>2</rows>
  <cols>1</cols>
  <dt>"3f"</dt>
  <data>
    10. 20. 700. -5.5 0.25 650.</data></tvecs_f>
<labels type_id="opencv-matrix">
  <rows>2</rows>
  <cols>3</cols>
  <dt>i</dt>
  <data>
    1 2 3 4 5 6</data></labels>
<mask type_id="opencv-matrix">
  <rows>2</rows>
  <cols>2</cols>
  <dt>u</dt>
  <data>
    0 255 7 9</data></mask>
<volume type_id="opencv-nd-matrix">
  <sizes>
    2 2 2 2</sizes>
  <dt>d</dt>
  <data>
    0. 0.5 1. 1.5 2. 2.5 3. 3.5 4. 4.5 5. 5.5 6. 6.5 7. 7.5</data></volume>
<numbers>
  1 2.5 -7 "a string"</numbers>
<views>
  <_>
    <file>view_0.png</file>
    <rms_px>0.12</rms_px>
    <index>0</index></_>
  <_>
    <file>"view 1.png"</file>
    <rms_px>0.25</rms_px>
    <index>1</index></_></views>
<rvec_list>
  <_ type_id="opencv-matrix">
    <rows>3</rows>
    <cols>1</cols>
    <dt>d</dt>
    <data>
      0.10000000000000001 0.20000000000000001 0.29999999999999999</data></_>
  <_ type_id="opencv-matrix">
    <rows>3</rows>
    <cols>1</cols>
    <dt>d</dt>
    <data>
      -0.10000000000000001 0. 0.050000000000000003</data></_></rvec_list>
<grid>
  <_>
    1 2 3</_>
  <_>
    4 5 6</_></grid>
<flow_seq>
  1 2
  <_>
    3 4.5</_></flow_seq>
<flow_map><width>1920</width>
  <height>1080</height>
  <label>"projector one"</label></flow_map>
<nested>
  <camera>
    <model>pinhole</model>
    <K type_id="opencv-matrix">
      <rows>3</rows>
      <cols>3</cols>
      <dt>f</dt>
      <data>
        2. 0. 0. 0. 2. 0. 0. 0. 2.</data></K>
    <size><w>640</w>
      <h>480</h></size></camera>
  <serial>A-113</serial></nested>
</opencv_storage>
