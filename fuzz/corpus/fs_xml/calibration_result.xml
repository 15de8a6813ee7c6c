<?xml version="1.0"?>
<opencv_storage>
<img_shape type_id="opencv-matrix">
  <rows>2</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    1024. 1280.</data></img_shape>
<rms>0.42542493326352931</rms>
<cam_int type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1754.1123627841946 0. 645.384741542759 0. 1752.9027557721547
    529.49022809895587 0. 0. 1.</data></cam_int>
<cam_dist type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    -0.071099999999999997 -0.185 0.00023000000000000001
    0.00055000000000000003 1.8400000000000001</data></cam_dist>
<proj_int type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    2496.6331464214782 0. 990.32167330402626 0. 2495.8149904072193
    547.00959472428224 0. 0. 1.</data></proj_int>
<proj_dist type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    -0.042500000000000003 -0.66000000000000003 -0.00068999999999999997
    0.00106 3.4569999999999999</data></proj_dist>
<rotation type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    0.99592273913694285 -0.0096071735295329107 0.089697268000437147
    0.0099661288588949078 0.99994401815826595 -0.0035548312293739669
    -0.089658094701687174 0.0044342717863108585 0.99596273187714623</data></rotation>
<translation type_id="opencv-matrix">
  <rows>3</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    -108.18012009065924 -5.1567303113233223 -15.731733622707548</data></translation>
</opencv_storage>
