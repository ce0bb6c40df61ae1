<?xml version="1.0" encoding="utf-8"?>
<!DOCTYPE TS>
<TS version="2.1">
<context>
    <name>App::Property</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/base.py" line="137"/>
        <source>Empty when the last recompute worked, else what went wrong</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Scan file: PLY, PCD, XYZ/ASC/CSV/TXT/PTS point lists, STL or OBJ meshes</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Length unit of the file (auto: mm unless the format or the part&apos;s size says else)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Diameter of the cell&apos;s tooling balls, whose points are left out (0: none)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Outlier removal: neighbours whose mean distance is compared</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Outlier removal: standard deviations above the mean that make an outlier</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Points in the file</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>How the units were decided</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Tooling balls found and left out</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="327"/>
        <source>The scan the nominal is fitted to</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="329"/>
        <source>RMS distance of the inliers from the fit</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="329"/>
        <source>Share of the points used in the fit</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="329"/>
        <source>Origin of the part frame (scanner frame, mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="329"/>
        <source>Outward normal (out of the material)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="394"/>
        <source>The fitted nominal</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="395"/>
        <source>Edge of the deviation map&apos;s cells</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="395"/>
        <source>Deviation drawn at full colour (0: the deepest defect&apos;s depth)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="395"/>
        <source>Deviations smaller than this are drawn grey</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="395"/>
        <source>Lowest cell of the map</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="395"/>
        <source>Highest cell of the map</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Colour of each drawn point</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="431"/>
        <source>The deviation map</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="432"/>
        <source>Depth below the nominal that is a defect</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="432"/>
        <source>Smaller regions are not defects</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="432"/>
        <source>Rim around each region counted in its volume (the shallow edge)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="432"/>
        <source>Defects found</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="432"/>
        <source>Missing material of all defects</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="432"/>
        <source>One line per defect</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="496"/>
        <source>The defects this one is taken from</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="497"/>
        <source>Number of the defect (1: the largest)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="497"/>
        <source>Missing material (integral of the depth)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="497"/>
        <source>Depth at the bottom</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="497"/>
        <source>Area below the nominal</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="497"/>
        <source>Centroid (scanner frame)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="604"/>
        <source>The defects to fill</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="606"/>
        <source>Process preset: a bundled name or a JSON file</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="606"/>
        <source>Height of one deposition layer</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="606"/>
        <source>Material left above the nominal to machine off</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="606"/>
        <source>even: equal layers; remainder: the last takes what is left; full: all full height</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="606"/>
        <source>Layers of all defects</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="606"/>
        <source>Height of each layer (mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="653"/>
        <source>The layers to fill with beads</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Raster along the defect&apos;s long axis (else RasterAngle)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Pass direction from the part&apos;s u axis</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Distance between neighbouring bead centres</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Bead overlap (w - L) / w</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Welding travel speed</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Beads of all layers</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Welded length</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Metal laid (length x bead area)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Predicted peak-to-valley of the repaired surface (worst defect)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Predicted lowest point of the repair above the nominal</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Predicted area left below the nominal</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Arc-on time (s)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="729"/>
        <source>TCP in the flange frame (KUKA X, Y, Z mm, A, B, C deg); calibrated when Poses are given</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="730"/>
        <source>Flange poses touching the tip: JSON [[x, y, z, a, b, c], ...] (robot base frame)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="730"/>
        <source>Flange pose with the torch perpendicular to base XY: [x, y, z, a, b, c] or empty</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="730"/>
        <source>RMS residual of the poses used</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="730"/>
        <source>Largest residual of the poses used</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="730"/>
        <source>Residual of each pose (mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="730"/>
        <source>Pose left out as bad (1-based; 0: none)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="730"/>
        <source>How well the poses fix the TCP</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="782"/>
        <source>Defects: the expected error is given at the largest</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="784"/>
        <source>Scanner frame in robot base coordinates (KUKA X, Y, Z mm, A, B, C deg); calibrated when Markers are given</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="786"/>
        <source>Marker centres: JSON {&quot;scanner&quot;: {id: [x, y, z]}, &quot;robot&quot;: {id: [x, y, z]}}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="786"/>
        <source>Marker localisation error if known (0: estimated from the residuals)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="786"/>
        <source>RMS marker residual</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="786"/>
        <source>Expected error at the target (RMS)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="786"/>
        <source>Markers left out as wrong</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="786"/>
        <source>Residual of each marker</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="844"/>
        <source>The beads to weld</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="844"/>
        <source>Torch TCP (empty: the robot model&apos;s default tool)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="844"/>
        <source>Scanner-to-robot frame (empty: part at the robot&apos;s work position)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Robot model</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Every pass reachable within limits and speeds</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Safe to run: the post writes a program</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Smallest distance of an axis from its limit</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Largest axis speed over its maximum</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Cycle time (s, a lower bound)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Air moves (s)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Arc on/off and interpass dwells (s)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>No contact of torch, links and obstacles</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Smallest distance of torch and links from the obstacles (0: not checked)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Smallest clearance of each body and where</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Weld passes</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Which base frame the program uses</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Why the plan is not safe to run</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Motion sample the robot is shown at: 0 is home, then every move in the order it runs (Remanu: Animate steps through them)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Motion samples advanced per frame of the animation (25 frames a second)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Motion samples (the simulation checked each)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>What the robot does at Step</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Axis angles A1..A6 at Step (deg)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>The robot base in the document&apos;s (scanner) frame</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>The torch TCP in the flange frame (KUKA $TOOL) the program uses</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>The robot&apos;s links, base first, flange last</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="850"/>
        <source>Pose of each link at Step in robot base coordinates (forward kinematics)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="991"/>
        <source>The simulated plan</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>KRL program name (the .src/.dat file names)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>TOOL_DATA number the program selects</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>BASE_DATA number the program selects</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>Arc switching: digital outputs with waits, or KUKA.ArcTech</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>$OUT number that starts the arc</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>$IN number waited for after arc on (0: no wait)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>Folder the program is written to (empty: the document&apos;s folder)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>Files of the program</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>The main .src file</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>The plan passed simulation and prediction</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Passes in a layer: zigzag (every other pass backwards), one_way (all the same way), contour (rings along the walls) or contour_raster (one ring, then raster passes inside it)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="654"/>
        <source>Between layers: reverse the start side, cross (also turn 90 deg), offset (reverse, passes shifted half a spacing) or none</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="993"/>
        <source>Seconds the arc-ok input is waited for before the arc goes off and the program halts at the bead&apos;s start (0: no limit)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>auto: leave out the table or fixture the part stands on, clamps and stray returns; none: keep every point (in the crop box)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Keep only the points inside the box CropMin..CropMax (drawn in the 3D view)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Crop box: lowest corner (scanner frame)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Crop box: highest corner (scanner frame)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Points of the part after outlier removal</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="224"/>
        <source>Points left out of the part and why (crop box, table, clamps, tooling balls, strays)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="329"/>
        <source>Nominal surface: plane, cylinder, sphere, cone, freeform, auto (the simplest that fits) or model (the CAD face or mesh in Model)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="329"/>
        <source>Kind model: the sound part, a CAD face (part.step#Face6, faces numbered from 1) or a mesh (STL, PLY, OBJ, OFF); registered to the scan</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="432"/>
        <source>Empty when the nominal explains the scan; else why it does not (the Layers then plan nothing)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="536"/>
        <source>The inspection whose material above the nominal is shown (its threshold and least area)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="538"/>
        <source>Regions above the nominal</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="538"/>
        <source>Material above the nominal, all regions</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="538"/>
        <source>Highest point above the nominal</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="538"/>
        <source>One line per region</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="566"/>
        <source>The deviation map whose scan (and cell) is meshed</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="568"/>
        <source>The scan is thinned to one point per voxel of this edge first (0: the deviation map&apos;s cell)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="568"/>
        <source>Poisson octree depth: finer detail, more triangles and time</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="568"/>
        <source>Triangles of the mesh</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="568"/>
        <source>Area of the mesh</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/cam.py" line="32"/>
        <source>The Remanu Program this operation posts</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/cam.py" line="34"/>
        <source>Make False, to prevent the operation from generating code</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="591"/>
        <source>The as-built scan whose rest is planned here (empty: the whole defect, planned with this object&apos;s parameters)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>As-built scan file, taken after some layers were welded (any pose of the scanner: the tooling balls register it)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Diameter of the tooling balls the as-built scan is registered on</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>The rest is tuned to this flatness (0: planned with the measured bead&apos;s own layer height)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Passes of the rest&apos;s layers (the Beads&apos; pattern when the re-scan was added)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Between the rest&apos;s layers (the Beads&apos; alternation when the re-scan was added)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>The plan that was welded, as a job folder (summary.json, surface.ply): written by Re-scan from the job, or one remanu plan wrote</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Robot model the engine checks the rest on (the job&apos;s Simulation checks it again)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>RMS residual of the registration to the first scan</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>How the scan was registered (method, tooling balls)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Planned layers found welded (the most of any defect)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Bead width fitted to the layers done (0: none done)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Bead height fitted to the layers done (0: none done)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Bead width of the process model the welded plan was made with</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Bead height of the process model the welded plan was made with</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Layer height the measured bead builds (area over spacing; 0: none done)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Layer height of the process model the welded plan was made with</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>The planned defects, in the order of the height lists</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Metal measured on each defect&apos;s deepest region since the first scan (mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Metal the welded plan predicted there for the layers done (mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>Missing material left, all defects</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1257"/>
        <source>One line per defect: layers done, measured against predicted, what is left</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>QObject</name>
    <message>
        <location filename="../../InitGui.py" line="51"/>
        <source>Remanu</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/animation.py" line="75"/>
        <source>Remanu: {label} has no motion to animate: {why}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/animation.py" line="75"/>
        <source>recompute it first</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/base.py" line="129"/>
        <source>Remanu: preferred preset {preset}: {error}; using paw-a3</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/base.py" line="267"/>
        <source>no {link} object is linked (property {link})</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/base.py" line="271"/>
        <source>{link} links {label}, which is not a Remanu object</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/base.py" line="294"/>
        <source>input {label} failed: {error}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/base.py" line="339"/>
        <source>Remanu: {label}: added {names} (file of an older version)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="255"/>
        <source>Remanu: close the open task panel first</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="180"/>
        <source>Remanu demo: exit status {status}, files in {folder}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="315"/>
        <source>no scan file given (property File)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="518"/>
        <source>defect {id} is not found any more ({count} defects)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1053"/>
        <source>no weld pass</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1054"/>
        <source>{label}: the plan is not safe to run, no program: {why}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1076"/>
        <source>{what} is not JSON: {error}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1084"/>
        <source>{label}: its repair job has no Program (add one with KRL post...)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="283"/>
        <source>Scan file</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="818"/>
        <source>Scans ({patterns})</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/preferences.py" line="28"/>
        <source>Output folder</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="839"/>
        <source>no scan file {file}: choose one with …</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="371"/>
        <source>{count} defect(s), {volume:.0f} mm³ missing in all</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="438"/>
        <source>{layers} layers, {beads} beads, {length:.0f} mm of weld, arc time {arc:.0f} s
predicted flatness {flatness:.3f} mm; lowest point {lowest:.3f} mm above the nominal; underfill {underfill:.1f} mm²</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="554"/>
        <source>Flange poses</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="643"/>
        <source>CSV (*.csv)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="574"/>
        <source>the plane pose is six numbers x, y, z, a, b, c</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="584"/>
        <source>{count} complete pose(s): at least 3 are needed</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="599"/>
        <source> (orientation not calibrated)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="602"/>
        <source>RMS {rms:.4f} mm, max {max:.4f} mm over {count} poses</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="606"/>
        <source>pose {number} looks bad: left out</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="612"/>
        <source>TCP calibration needs at least 3 complete poses</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="640"/>
        <source>Scanner markers</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="643"/>
        <source>Robot markers</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="694"/>
        <source>{count} complete marker(s): at least 3 are needed</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="710"/>
        <source>RMS {rms:.4f} mm over {count} markers</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="712"/>
        <source>; left out as wrong: {markers}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="715"/>
        <source>expected error at defect {number}: {error:.4f} mm RMS</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="721"/>
        <source>frame calibration needs at least 3 markers measured in both</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="763"/>
        <source>not safe to run, no program: {problems}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="766"/>
        <source>{files}: {passes} passes, cycle time {cycle:.0f} s, joint margin {margin:.1f} deg</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="779"/>
        <source>Remanu: wrote {files}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="782"/>
        <source>Remanu: the plan is not safe to run: no program written</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/view_providers.py" line="247"/>
        <source>Remanu: {label}: the robot cannot be drawn: {error}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="355"/>
        <source>Kind is model but no model file is given (property Model)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/cam.py" line="48"/>
        <source>{label}: no Program linked</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/cam.py" line="57"/>
        <source>{label} has no Program: add one with KRL post... first</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/cam.py" line="62"/>
        <source>{label} has no defect solid for CAM&apos;s model</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/cam.py" line="69"/>
        <source>{label} (KRL)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/cam.py" line="77"/>
        <source>{label} CAM</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="210"/>
        <source>Remanu: {label} made; CAM&apos;s Post Process writes {file}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/dependencies.py" line="125"/>
        <source>Every Python package the workbench uses can be imported.</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/dependencies.py" line="128"/>
        <source>Installing {names}</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/dependencies.py" line="128"/>
        <source>Cancel</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/dependencies.py" line="149"/>
        <source>Installed into {folder}. Restart FreeCAD to load the workbench.</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1338"/>
        <source>no as-built scan file given (property File)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1340"/>
        <source>no job folder of the welded plan given (property JobFolder)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1412"/>
        <source>{label} has no Simulation: plan the job before a re-scan</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/objects.py" line="1415"/>
        <source>{label} plans the rest of a re-scan already: change that AsBuilt&apos;s file, or remove it first</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="818"/>
        <source>As-built scan file</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="861"/>
        <source>Choose the as-built scan, then Measure</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="866"/>
        <source>not measured yet: Measure</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="869"/>
        <source>registered on {how}: RMS {rms:.3f} mm; {done} layer(s) done</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="872"/>
        <source>bead measured {width:.2f} x {height:.2f} mm (model {model_width:.2f} x {model_height:.2f} mm); layer {layer:.3f} mm (model {model_layer:.3f} mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="888"/>
        <source>{volume:.0f} mm³ left to weld; OK plans the rest</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/panels.py" line="446"/>
        <source>The rest after {label}, re-planned with the bead measured: the values here do not apply while it is in the job</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>RemanuDefects</name>
    <message>
        <location filename="../ui/defects.ui" line="6"/>
        <source>Defect detection</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="12"/>
        <source>Detection</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="18"/>
        <source>Threshold</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="124"/>
        <source> mm</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="43"/>
        <source>Depth below the nominal that counts as a defect</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="50"/>
        <source>Minimum area</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="60"/>
        <source> mm²</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="75"/>
        <source>Smaller regions are not defects</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="82"/>
        <source>Margin</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="107"/>
        <source>Rim around each region counted in its volume</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="114"/>
        <source>Map cell</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="139"/>
        <source>Edge of the deviation map&apos;s cells</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="149"/>
        <source>Live preview</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="155"/>
        <source>Find the defects again as the values change</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="162"/>
        <source>The defects found with these values</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="172"/>
        <source>Defect</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="177"/>
        <source>Volume (mm³)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="182"/>
        <source>Depth (mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/defects.ui" line="187"/>
        <source>Area (mm²)</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>RemanuFrame</name>
    <message>
        <location filename="../ui/frame.ui" line="6"/>
        <source>Frame calibration</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="12"/>
        <source>Markers measured by the scanner and touched by the robot, matched by id: at least 3, not on one line, spread around the defect; 5 or more find a wrong one.</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="22"/>
        <source>Marker centres in the scanner frame and in the robot base frame; outliers are highlighted</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="32"/>
        <source>Id</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="37"/>
        <source>Scanner X</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="42"/>
        <source>Scanner Y</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="47"/>
        <source>Scanner Z</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="52"/>
        <source>Robot X</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="57"/>
        <source>Robot Y</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="62"/>
        <source>Robot Z</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="67"/>
        <source>Residual (mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="77"/>
        <source>Add</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="80"/>
        <source>Add an empty marker</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="87"/>
        <source>Remove</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="90"/>
        <source>Remove the selected markers</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="97"/>
        <source>Paste</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="100"/>
        <source>Paste markers: id and six numbers per line</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="107"/>
        <source>Scanner CSV…</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="110"/>
        <source>Read scanner markers (id,x,y,z)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="117"/>
        <source>Robot CSV…</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="120"/>
        <source>Read robot markers (id,x,y,z)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="131"/>
        <source>Marker error</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="141"/>
        <source> mm</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/frame.ui" line="156"/>
        <source>Marker localisation error if known (0: estimated)</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>RemanuJob</name>
    <message>
        <location filename="../ui/job.ui" line="6"/>
        <source>New repair job</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="12"/>
        <source>Scan</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="18"/>
        <source>File</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="30"/>
        <source>The scan: PLY, PCD, XYZ/ASC/CSV/TXT/PTS, STL or OBJ</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="33"/>
        <source>scan file</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="143"/>
        <source>…</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="43"/>
        <source>Choose the scan file</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="52"/>
        <source>Units</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="62"/>
        <source>Length unit of the file; auto: mm unless the part would be under 2 mm</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="75"/>
        <source>Process and cell</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="81"/>
        <source>Process preset</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="91"/>
        <source>A bundled preset or a preset JSON file</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="101"/>
        <source>Robot</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="111"/>
        <source>Robot model of the cell</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="121"/>
        <source>Output folder</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="133"/>
        <source>Where the KRL program is written (empty: beside the document)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="146"/>
        <source>Choose the output folder</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="158"/>
        <source>Create and compute every stage (nominal to program)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/job.ui" line="164"/>
        <source>Off: only the job and its Scan; add the stages with the toolbar</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>RemanuLayers</name>
    <message>
        <location filename="../ui/layers.ui" line="6"/>
        <source>Layers and beads</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="12"/>
        <source>Layers</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="18"/>
        <source>Process preset</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="28"/>
        <source>Process preset: sets the values below</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="38"/>
        <source>Layer height</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="181"/>
        <source> mm</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="63"/>
        <source>Height of one deposition layer</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="70"/>
        <source>Overbuild</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="95"/>
        <source>Material left above the nominal to machine off</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="102"/>
        <source>Layer heights</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="112"/>
        <source>even: equal layers; remainder: the last takes what is left; full: all full</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="125"/>
        <source>Beads</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="131"/>
        <source>Pattern</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="151"/>
        <source>Between layers</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="171"/>
        <source>Centre spacing</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="196"/>
        <source>Distance between neighbouring bead centres</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="203"/>
        <source>Overlap ratio</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="228"/>
        <source>Bead overlap (w - L) / w</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="235"/>
        <source>Travel speed</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="245"/>
        <source> m/min</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="260"/>
        <source>Welding travel speed</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="312"/>
        <source>Predict</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="315"/>
        <source>Plan the beads with these values and predict the repaired surface</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="141"/>
        <source>zigzag: every other pass backwards; one_way: all the same way; contour: rings along the walls; contour_raster: one ring, then raster passes inside it</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="161"/>
        <source>reverse the start side, cross (turn 90 deg), offset (reverse, passes shifted half a spacing) or none</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="267"/>
        <source>Raster along the defect&apos;s long axis</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="270"/>
        <source>Run the raster passes along each defect&apos;s long axis (else at the raster angle below)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="277"/>
        <source>Raster angle</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="287"/>
        <source> °</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/layers.ui" line="302"/>
        <source>Pass direction from the part&apos;s u axis</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>RemanuPost</name>
    <message>
        <location filename="../ui/post.ui" line="6"/>
        <source>KRL post</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="12"/>
        <source>Program</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="18"/>
        <source>Name</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="28"/>
        <source>KRL program name (file names)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="38"/>
        <source>Tool number</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="54"/>
        <source>TOOL_DATA number the program selects</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="61"/>
        <source>Base number</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="77"/>
        <source>BASE_DATA number the program selects</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="84"/>
        <source>Output folder</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="96"/>
        <source>Where the .src/.dat are written (empty: beside the document)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="106"/>
        <source>…</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="109"/>
        <source>Choose the output folder</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="121"/>
        <source>Weld I/O</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="127"/>
        <source>Arc switching</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="137"/>
        <source>digital: $OUT with waits; arctech: KUKA.ArcTech</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="147"/>
        <source>Arc on output</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="163"/>
        <source>$OUT number that starts the arc</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="170"/>
        <source>Arc OK input</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="186"/>
        <source>$IN waited for after arc on (0: no wait)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="196"/>
        <source>Write the program on OK</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="202"/>
        <source>Write the .src and .dat into the output folder</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/post.ui" line="222"/>
        <source>The main .src file</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>RemanuPreferences</name>
    <message>
        <location filename="../ui/preferences.ui" line="6"/>
        <source>Remanu</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/preferences.ui" line="12"/>
        <source>Defaults of new repair jobs</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/preferences.ui" line="18"/>
        <source>Process preset</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/preferences.ui" line="28"/>
        <source>A bundled preset or a preset JSON file</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/preferences.ui" line="38"/>
        <source>Robot model</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/preferences.ui" line="48"/>
        <source>Robot model of the cell</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/preferences.ui" line="58"/>
        <source>Output folder</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/preferences.ui" line="70"/>
        <source>Where programs are written (empty: beside the document)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/preferences.ui" line="80"/>
        <source>…</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/preferences.ui" line="83"/>
        <source>Choose the output folder</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>RemanuRescan</name>
    <message>
        <location filename="../ui/rescan.ui" line="6"/>
        <source>Re-scan</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="12"/>
        <source>As-built scan</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="18"/>
        <source>Scan file</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="27"/>
        <source>The part scanned after some layers were welded, in any pose of the scanner</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="34"/>
        <source>…</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="43"/>
        <source>Tooling balls</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="76"/>
        <source> mm</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="62"/>
        <source>Diameter of the tooling balls the scan is registered to the first scan on</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="69"/>
        <source>Flatness target</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="91"/>
        <source>The rest is tuned to this flatness (0: the measured bead&apos;s own layer height)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="101"/>
        <source>Measure</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="104"/>
        <source>Register the scan, measure what was welded and plan the rest (OK then re-plans the job)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="121"/>
        <source>Per defect: metal measured on its deepest region against what the plan predicted for the layers done</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="131"/>
        <source>Defect</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="136"/>
        <source>Layers done</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="141"/>
        <source>Measured (mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="146"/>
        <source>Predicted (mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/rescan.ui" line="151"/>
        <source>Layers left</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>RemanuTcp</name>
    <message>
        <location filename="../ui/tcp.ui" line="6"/>
        <source>TCP calibration</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="12"/>
        <source>Flange poses (robot base frame, KUKA X Y Z mm, A B C deg) touching one fixed tip, torch tilted 20 to 45 deg in different directions: at least 3, better 5 or more.</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="22"/>
        <source>Type, paste or read the poses; the residual of each is shown as you go</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="32"/>
        <source>X</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="37"/>
        <source>Y</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="42"/>
        <source>Z</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="47"/>
        <source>A</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="52"/>
        <source>B</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="57"/>
        <source>C</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="62"/>
        <source>Residual (mm)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="72"/>
        <source>Add</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="75"/>
        <source>Add an empty pose</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="82"/>
        <source>Remove</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="85"/>
        <source>Remove the selected poses</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="92"/>
        <source>Paste</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="95"/>
        <source>Paste poses: one per line, six numbers</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="102"/>
        <source>Read CSV…</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="105"/>
        <source>Read a CSV with header x,y,z,a,b,c</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="116"/>
        <source>Plane pose</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="126"/>
        <source>Flange pose with the torch perpendicular to base XY (tool orientation)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../ui/tcp.ui" line="129"/>
        <source>x, y, z, a, b, c (optional)</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Animate</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Animate robot</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Move the robot along the simulated motion; again to stop (the Simulation&apos;s Step is the pose shown)</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_CalibrateFrame</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Calibrate frame...</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>The scanner-to-robot frame from markers measured in both</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_CalibrateTcp</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Calibrate TCP...</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>The torch TCP from flange poses touching one fixed tip</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_CamJob</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>CAM Job for the program</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>A FreeCAD CAM Job posting the repair program with the remanu_krl post: select it, CAM &gt; Post Process writes the .src/.dat pair</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Defects</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Detect defects...</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Find the defects: threshold, margin, live preview; one solid per defect</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Demo</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Remanu demo</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Plan the paper&apos;s sample repair (A3 plate with two grooves) and open it</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Deviation</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Deviation map</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>The scan&apos;s deviation from the nominal, shown as colours</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_InstallDependencies</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/dependencies.py" line="110"/>
        <source>Install Python dependencies...</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/dependencies.py" line="111"/>
        <source>Install the Python packages the workbench needs (open3d, python-fcl, ...) with FreeCAD&apos;s own Python, into FreeCAD&apos;s AdditionalPythonPackages</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Job</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>New repair job...</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>A repair job from a scan file: the Scan, or every stage computed</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Layers</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Layers and beads...</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Slice the defects into layers and plan the beads; predicted flatness</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Machining</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="99"/>
        <source>Finish milling (CAM Job)</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="99"/>
        <source>A FreeCAD CAM Job milling the predicted deposit back to the nominal (machining frame: Z = 0 on the nominal): the nominal as model, the deposit as stock, roughing and finish pockets over the repaired regions</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Nominal</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Fit nominal</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Fit the nominal surface to the job&apos;s scan</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_PlanAll</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Plan all stages</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Add every missing stage after the scan and compute the job</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Post</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>KRL post...</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Write the KUKA KRL program (.src/.dat) of a plan that is safe to run</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Rescan</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="89"/>
        <source>Re-scan...</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="89"/>
        <source>Import a scan taken after some layers were welded: the layers done and the bead measured, and the job&apos;s layers, beads and program re-planned for the rest</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Remanu_Simulate</name>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>Simulate robot</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../RemanuWorkbench/gui/commands.py" line="39"/>
        <source>The program on the robot: reach, joint limits, cycle time</source>
        <translation type="unfinished"></translation>
    </message>
</context>
<context>
    <name>Workbench</name>
    <message>
        <location filename="../../InitGui.py" line="49"/>
        <source>Remanu</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../InitGui.py" line="22"/>
        <source>Robotic weld repair: scan, defects, layers, beads, robot simulation, KUKA KRL</source>
        <translation type="unfinished"></translation>
    </message>
    <message>
        <location filename="../../InitGui.py" line="43"/>
        <source>Remanu: cannot load the workbench: {error}. Reinstall its Python packages (Remanu &gt; Install Python dependencies, or make install in the Remanu checkout)</source>
        <translation type="unfinished"></translation>
    </message>
</context>
</TS>
